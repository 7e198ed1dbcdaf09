//! What the loop checks in features it is handed (a detector of the caller's own: Python's
//! `step(features)`, [`super::run::Simulator::step_given`]) before the controller sees them: an
//! image whose corners could not be the face it servos on is dropped, as the built-in detector
//! drops one it cannot read, with the reason as the run's vision event. Three checks, each from
//! the measurements alone (never the truth):
//!
//! - **On the border**: a corner within [`BORDER_PX`] of the image's edge, or outside it: the face
//!   is cut by the edge, and the four points are the cut polygon's, not the face's corners.
//! - **The face's shape**: the four corners, in their order, make a convex quadrilateral that runs
//!   as the face does in every view (a negative signed area in u, v): crossed or mirrored corners
//!   are not the face.
//! - **A jump no motion explains**: a corner that moved further since the last image accepted
//!   than the rig at its speed limits and the cube at its peak speed can move it
//!   ([`max_image_motion_px`]), at the depth the last stereo pair gave.

use nalgebra::Point2;

use crate::servo::POINTS;
use crate::vision::{DetectionFailure, StereoMeasurement};

/// How close to the image's edge a corner may lie, pixels.
pub const BORDER_PX: f64 = 1.0;

/// Images apart past which a jump is not judged (the motion since is not bounded well).
const JUMP_MAX_GAP: usize = 5;

/// The motion bound's slack, pixels (a detector's noise, rounding).
const JUMP_SLACK_PX: f64 = 3.0;

/// What the checks need of the run: the image size, the lens, the rig and the speeds.
#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub cx: f64,
    pub cy: f64,
    pub baseline_m: f64,
    pub dt: f64,
    /// The rig's speed limits, m/s and rad/s.
    pub max_linear: f64,
    pub max_angular: f64,
    /// The cube's peak speed, m/s.
    pub cube_speed: f64,
}

/// The furthest a point at depth `z` (m), `r` px from the principal point, moves in the image in
/// `steps` control periods with the rig at its speed limits and the cube at its peak speed: the
/// translation's fx·(v + v_cube)·Δt / z, and the rotation's fx·ω·Δt·(1 + r²/fx²) (the image
/// motion of a point under a rotation is largest at the image's edge).
pub fn max_image_motion_px(l: &Limits, z: f64, r: f64, steps: usize) -> f64 {
    let dt = l.dt * steps as f64;
    l.fx * (l.max_linear + l.cube_speed) * dt / z + l.fx * l.max_angular * dt * (1.0 + (r / l.fx).powi(2))
}

/// The state of the checks between steps: the last accepted corners of each image, when, and
/// the depth the last stereo pair gave.
/// Four corners of one image, each where found.
type Corners = [Option<Point2<f64>>; POINTS];

#[derive(Debug, Clone, Default)]
pub struct Checks {
    last: [Option<(Corners, usize)>; 2],
    depth_m: Option<f64>,
}

fn rejected(why: String) -> Option<DetectionFailure> {
    Some(DetectionFailure::Rejected { why })
}

/// Twice the signed area of a quadrilateral in (u, v).
fn signed_area(p: &[Point2<f64>; POINTS]) -> f64 {
    (0..POINTS).map(|i| p[i].x * p[(i + 1) % POINTS].y - p[(i + 1) % POINTS].x * p[i].y).sum()
}

impl Checks {
    /// `m` with every image that fails a check dropped (its corners removed, the reason as its
    /// failure), at control step `step`.
    pub fn check(&mut self, mut m: StereoMeasurement, step: usize, l: &Limits) -> StereoMeasurement {
        let mut verdicts = [None, None];
        for (eye, verdict) in verdicts.iter_mut().enumerate() {
            let corners = if eye == 0 { &m.left } else { &m.right };
            *verdict = self.judge(eye, corners, step, l);
        }
        for (eye, verdict) in verdicts.into_iter().enumerate() {
            let (corners, failure) =
                if eye == 0 { (&mut m.left, &mut m.left_failure) } else { (&mut m.right, &mut m.right_failure) };
            match verdict {
                Some(why) => {
                    *corners = [None; POINTS];
                    *failure = Some(why);
                }
                None if corners.iter().any(Option::is_some) => self.last[eye] = Some((*corners, step)),
                None => {}
            }
        }
        // The depth of the face from the pair accepted (a rectified rig: Z = fx·b / disparity).
        let disparities: Vec<f64> =
            (0..POINTS).filter_map(|k| Some(m.left[k]?.x - m.right[k]?.x)).filter(|d| *d > 0.0).collect();
        if !disparities.is_empty() {
            let mean = disparities.iter().sum::<f64>() / disparities.len() as f64;
            self.depth_m = Some(l.fx * l.baseline_m / mean);
        }
        m
    }

    fn judge(&self, eye: usize, corners: &Corners, step: usize, l: &Limits) -> Option<DetectionFailure> {
        let (w, h) = (l.width as f64, l.height as f64);
        // Pixel centres run from 0 to w − 1.
        let inside = |p: &Point2<f64>| {
            p.x >= BORDER_PX && p.y >= BORDER_PX && p.x <= w - 1.0 - BORDER_PX && p.y <= h - 1.0 - BORDER_PX
        };
        if let Some((k, p)) = corners.iter().enumerate().find_map(|(k, p)| p.filter(|p| !inside(p)).map(|p| (k, p))) {
            return rejected(format!(
                "corner {k} at ({:.1}, {:.1}) lies on the image's border: the face is cut by the edge, so these \
                 are not its corners",
                p.x, p.y
            ));
        }
        if let [Some(a), Some(b), Some(c), Some(d)] = *corners {
            let q = [a, b, c, d];
            let turns: Vec<f64> = (0..POINTS)
                .map(|i| {
                    let (p0, p1, p2) = (q[i], q[(i + 1) % POINTS], q[(i + 2) % POINTS]);
                    (p1 - p0).perp(&(p2 - p1))
                })
                .collect();
            if signed_area(&q) >= 0.0 {
                return rejected(
                    "the corners run clockwise as the image is displayed (u right, v down): mirrored or in \
                     the wrong order; the face's run 0 → 1 → 2 → 3 counter-clockwise"
                        .into(),
                );
            }
            if turns.iter().any(|t| *t >= 0.0) {
                return rejected("the corners do not make a convex quadrilateral: not the face".into());
            }
        }
        let (Some((last, at)), Some(z)) = (&self.last[eye], self.depth_m) else { return None };
        let gap = step.saturating_sub(*at);
        if gap == 0 || gap > JUMP_MAX_GAP {
            return None;
        }
        for k in 0..POINTS {
            if let (Some(p), Some(q)) = (corners[k], last[k]) {
                let r = (p.x - l.cx).hypot(p.y - l.cy).max((q.x - l.cx).hypot(q.y - l.cy));
                let bound = max_image_motion_px(l, z, r, gap) + JUMP_SLACK_PX;
                let moved = (p - q).norm();
                if moved > bound {
                    return rejected(format!(
                        "corner {k} moved {moved:.1} px in {gap} step(s), more than the rig and the cube can move it \
                         ({bound:.1} px at {z:.2} m)"
                    ));
                }
            }
        }
        None
    }
}

/// Why features handed in would make a grasp miss, from the last full measurement of the servo
/// and the exact corners then (`(ul, vl, ur, vr)` per corner): numbered some places off (a
/// cyclic shift, or the mirrored order, matches the truth where the numbering as given does
/// not), or simply far from the corners. None when they were within a few pixels.
pub fn diagnose(measured: &super::plan::CornerPixels, truth: &super::plan::CornerPixels) -> Option<String> {
    const CLOSE_PX: f64 = 5.0;
    let off = |map: &dyn Fn(usize) -> usize| -> f64 {
        (0..POINTS)
            .flat_map(|k| {
                let (m, t) = (measured[k], truth[map(k)]);
                [(m[0] - t[0]).hypot(m[1] - t[1]), (m[2] - t[2]).hypot(m[3] - t[3])]
            })
            .filter(|e| e.is_finite())
            .fold(0.0, f64::max)
    };
    let as_given = off(&|k| k);
    if as_given <= CLOSE_PX {
        return None;
    }
    for shift in 1..POINTS {
        if off(&|k| (k + shift) % POINTS) <= CLOSE_PX {
            return Some(format!(
                "the features handed in were numbered {shift} place(s) off: the corner given as k was the face's \
                 corner k + {shift} (mod 4) ({as_given:.0} px from the corners as numbered); corner 0 is the one \
                 next to the mark, and 0 → 1 → 2 → 3 run counter-clockwise as the image is displayed"
            ));
        }
    }
    Some(format!(
        "at the end of the servo the features handed in were {as_given:.0} px from the face's corners: the controller \
         servoed on something else"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> Limits {
        Limits {
            width: 640,
            height: 480,
            fx: 600.0,
            cx: 319.5,
            cy: 239.5,
            baseline_m: 0.1,
            dt: 0.02,
            max_linear: 0.25,
            max_angular: 1.0,
            cube_speed: 0.0,
        }
    }

    /// A face seen head-on, 100 px wide, around (u, v), as the face runs (0 bottom-left).
    fn face(u: f64, v: f64) -> [Option<Point2<f64>>; POINTS] {
        [(-50.0, 50.0), (50.0, 50.0), (50.0, -50.0), (-50.0, -50.0)].map(|(du, dv)| Some(Point2::new(u + du, v + dv)))
    }

    fn pair(u: f64, v: f64) -> StereoMeasurement {
        StereoMeasurement { left: face(u + 50.0, v), right: face(u - 50.0, v), ..Default::default() }
    }

    #[test]
    fn the_face_passes_and_each_fault_is_named() {
        let l = limits();
        let mut c = Checks::default();
        let ok = c.check(pair(320.0, 240.0), 0, &l);
        assert!(ok.left_failure.is_none() && ok.right_failure.is_none() && ok.left[0].is_some());
        // Depth from the disparity: 100 px at fx 600, b 0.1 m: 0.6 m.
        assert!((c.depth_m.unwrap() - 0.6).abs() < 1e-12);
        // A few pixels of motion: accepted. The bound at 0.6 m, one step: 600·0.25·0.02/0.6 = 5 px
        // of translation, plus the rotation's 12 px and more at the edge.
        let moved = c.check(pair(326.0, 240.0), 1, &l);
        assert!(moved.left_failure.is_none(), "{:?}", moved.left_failure);
        // A 60 px jump in one step: rejected, both images.
        let jumped = c.check(pair(386.0, 240.0), 2, &l);
        let why = jumped.left_failure.as_ref().map(|f| f.to_string()).unwrap_or_default();
        assert!(why.contains("moved") && jumped.left[0].is_none(), "{why}");
        // Mirrored order.
        let mut m = pair(326.0, 240.0);
        m.left = [m.left[0], m.left[3], m.left[2], m.left[1]];
        let why = c.check(m, 3, &l).left_failure.map(|f| f.to_string()).unwrap_or_default();
        assert!(why.contains("clockwise"), "{why}");
        // On the border.
        let mut m = pair(326.0, 240.0);
        m.right[1] = Some(Point2::new(0.5, 200.0));
        let checked = c.check(m, 4, &l);
        assert!(checked.right_failure.map(|f| f.to_string()).unwrap_or_default().contains("border"));
        assert!(checked.left_failure.is_none(), "the other image stands");
        // Crossed (a bow tie): 0 and 1 swapped.
        let mut m = pair(326.0, 240.0);
        m.left.swap(0, 1);
        let why = c.check(m, 5, &l).left_failure.map(|f| f.to_string()).unwrap_or_default();
        assert!(why.contains("convex") || why.contains("clockwise"), "{why}");
    }

    #[test]
    fn a_missed_grasp_is_explained_by_the_numbering() {
        let truth: crate::sim::plan::CornerPixels = [
            [270.0, 290.0, 170.0, 290.0],
            [370.0, 290.0, 270.0, 290.0],
            [370.0, 190.0, 270.0, 190.0],
            [270.0, 190.0, 170.0, 190.0],
        ];
        assert_eq!(diagnose(&truth, &truth), None);
        let shifted: crate::sim::plan::CornerPixels = std::array::from_fn(|k| truth[(k + 1) % 4]);
        let why = diagnose(&shifted, &truth).unwrap();
        assert!(why.contains("numbered 1 place(s) off"), "{why}");
        let mut far = truth;
        far[2][0] += 40.0;
        assert!(diagnose(&far, &truth).unwrap().contains("40 px from the face's corners"));
    }

    #[test]
    fn the_motion_bound_is_the_pinhole_image_motion() {
        let l = limits();
        // At the principal point: translation fx·v·Δt/z and rotation fx·ω·Δt.
        let m = max_image_motion_px(&l, 0.5, 0.0, 1);
        assert!((m - (600.0 * 0.25 * 0.02 / 0.5 + 600.0 * 0.02)).abs() < 1e-12, "{m}");
        // Twice the time, twice the motion.
        assert!((max_image_motion_px(&l, 0.5, 100.0, 2) - 2.0 * max_image_motion_px(&l, 0.5, 100.0, 1)).abs() < 1e-9);
    }
}
