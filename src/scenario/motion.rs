//! The scripted motion of the cube and of the fixture: where a target is at any time, its peak
//! speed, and the same path at another speed.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::setting::InvalidSetting;

/// What the cube does over time (world frame, z up).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Motion {
    /// Stays where it is.
    #[default]
    Static,
    /// Constant velocity (m/s).
    Linear { velocity: [f64; 3] },
    /// p(t) = p0 + amplitude·sin(2π·frequency·t + phase): peak speed 2π·f·|amplitude|.
    Sinusoidal {
        amplitude: [f64; 3],
        frequency_hz: f64,
        #[serde(default)]
        phase_rad: f64,
    },
    /// A circle of `radius` in the table plane at `frequency_hz` revolutions per second.
    Circular { radius: f64, frequency_hz: f64 },
    /// Piecewise-linear through (time s, x, y, z) offsets, held after the last one.
    Waypoints { points: Vec<[f64; 4]> },
}

impl Motion {
    /// Offset of the cube from its start position at time t.
    pub fn offset(&self, t: f64) -> Vector3<f64> {
        let tau = std::f64::consts::TAU;
        match self {
            Motion::Static => Vector3::zeros(),
            Motion::Linear { velocity } => Vector3::from(*velocity) * t,
            Motion::Sinusoidal { amplitude, frequency_hz, phase_rad } => {
                Vector3::from(*amplitude) * ((tau * frequency_hz * t + phase_rad).sin() - phase_rad.sin())
            }
            Motion::Circular { radius, frequency_hz } => {
                let a = tau * frequency_hz * t;
                Vector3::new(radius * (a.cos() - 1.0), radius * a.sin(), 0.0)
            }
            Motion::Waypoints { points } => {
                let Some(first) = points.first() else { return Vector3::zeros() };
                if t <= first[0] {
                    return Vector3::new(first[1], first[2], first[3]);
                }
                for w in points.windows(2) {
                    let (a, b) = (w[0], w[1]);
                    if t <= b[0] {
                        let s = (t - a[0]) / (b[0] - a[0]);
                        return Vector3::new(a[1], a[2], a[3]) * (1.0 - s) + Vector3::new(b[1], b[2], b[3]) * s;
                    }
                }
                let l = points[points.len() - 1];
                Vector3::new(l[1], l[2], l[3])
            }
        }
    }

    /// The largest speed of the motion, m/s.
    pub fn peak_speed(&self) -> f64 {
        let tau = std::f64::consts::TAU;
        match self {
            Motion::Static => 0.0,
            Motion::Linear { velocity } => Vector3::from(*velocity).norm(),
            Motion::Sinusoidal { amplitude, frequency_hz, .. } => tau * frequency_hz * Vector3::from(*amplitude).norm(),
            Motion::Circular { radius, frequency_hz } => tau * frequency_hz * radius.abs(),
            Motion::Waypoints { points } => points
                .windows(2)
                .map(|w| {
                    let d = Vector3::new(w[1][1] - w[0][1], w[1][2] - w[0][2], w[1][3] - w[0][3]);
                    d.norm() / (w[1][0] - w[0][0])
                })
                .fold(0.0, f64::max),
        }
    }

    /// The same path scaled in space so that its peak speed becomes `speed` (m/s); `None` for a
    /// static cube, which has no path to scale.
    pub fn with_peak_speed(&self, speed: f64) -> Option<Motion> {
        let peak = self.peak_speed();
        if !(peak > 0.0) {
            return None;
        }
        let k = speed / peak;
        let scale = |v: [f64; 3]| v.map(|x| x * k);
        Some(match self.clone() {
            Motion::Static => return None,
            Motion::Linear { velocity } => Motion::Linear { velocity: scale(velocity) },
            Motion::Sinusoidal { amplitude, frequency_hz, phase_rad } => {
                Motion::Sinusoidal { amplitude: scale(amplitude), frequency_hz, phase_rad }
            }
            Motion::Circular { radius, frequency_hz } => Motion::Circular { radius: radius * k, frequency_hz },
            Motion::Waypoints { points } => {
                Motion::Waypoints { points: points.into_iter().map(|p| [p[0], p[1] * k, p[2] * k, p[3] * k]).collect() }
            }
        })
    }

    /// The problem of a motion no cube can follow.
    pub(super) fn validate(&self) -> Result<(), InvalidSetting> {
        match self {
            Motion::Sinusoidal { frequency_hz, .. } | Motion::Circular { frequency_hz, .. }
                if !(*frequency_hz >= 0.0) =>
            {
                Err(InvalidSetting::new("cube.motion.frequency_hz", frequency_hz, "must be ≥ 0"))
            }
            Motion::Waypoints { points } if points.windows(2).any(|w| !(w[1][0] > w[0][0])) => {
                Err(InvalidSetting::new("cube.motion.points", format!("{points:?}"), "times must increase"))
            }
            _ => Ok(()),
        }
    }
}
