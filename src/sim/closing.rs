//! The closing motions of a task: along the tool axis onto the target from where the servo
//! converged (the grasp's approach, the insertion), and the straight rise after the gripper
//! closes or opens, each over a rest-to-rest speed profile that ends on a frame.

use nalgebra::Isometry3;

/// A closing motion along the tool axis (the grasp's approach, the insertion), from the pose
/// where the servo converged: the tool centre point comes down `profile` from its standoff.
#[derive(Debug, Clone, Copy)]
pub struct Closing {
    /// The step it started at.
    pub k0: usize,
    pub world_from_rig_at_convergence: Isometry3<f64>,
    pub profile: Profile,
}

/// A straight rise from where the gripper closed or opened, from step `k0`.
#[derive(Debug, Clone, Copy)]
pub struct Rise {
    pub k0: usize,
    pub start: Isometry3<f64>,
}

/// A rest-to-rest motion over `distance` (m) with a trapezoidal speed profile (at most `speed`,
/// accelerating and braking at `accel`), slowed just enough to end exactly on a frame: it is
/// over after `steps` control periods, a count, never a float compared for equality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    pub distance: f64,
    pub speed: f64,
    pub accel: f64,
    pub dt: f64,
    /// Frames until the motion is over.
    pub steps: usize,
    /// Time scale ≤ 1 that stretches the nominal profile onto `steps` frames.
    scale: f64,
}

impl Profile {
    pub fn new(distance: f64, speed: f64, accel: f64, dt: f64) -> Profile {
        let nominal = if distance * accel <= speed * speed {
            2.0 * (distance / accel).sqrt()
        } else {
            distance / speed + speed / accel
        };
        let steps = (nominal / dt).ceil().max(1.0) as usize;
        Profile { distance, speed, accel, dt, steps, scale: nominal / (steps as f64 * dt) }
    }

    /// How far the motion has gone after `n` frames (the whole distance from `steps` on).
    pub fn travelled(&self, n: usize) -> f64 {
        if n >= self.steps {
            return self.distance;
        }
        let tau = n as f64 * self.dt * self.scale;
        let (v, a) = (self.speed.min((self.distance * self.accel).sqrt()), self.accel);
        let t_ramp = v / a;
        let t_end = self.steps as f64 * self.dt * self.scale;
        let d = if tau < t_ramp {
            0.5 * a * tau * tau
        } else if tau <= t_end - t_ramp {
            0.5 * a * t_ramp * t_ramp + v * (tau - t_ramp)
        } else {
            let left = t_end - tau;
            self.distance - 0.5 * a * left * left
        };
        d.clamp(0.0, self.distance)
    }

    /// What is left of the distance after `n` frames: exactly zero from `steps` on.
    pub fn remaining(&self, n: usize) -> f64 {
        if n >= self.steps {
            0.0
        } else {
            (self.distance - self.travelled(n)).max(0.0)
        }
    }
}
