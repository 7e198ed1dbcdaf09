//! Numerical inverse kinematics: damped least squares on a link's pose, within joint limits.

use nalgebra::{DMatrix, DVector, Isometry3, Vector6};

use super::chain::Chain;
use super::error::RobotError;

/// The pose error of `current` against `target` as a twist in the root frame: (position error,
/// rotation vector).
fn pose_error(current: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

impl Chain {
    /// Joint values that put `link` at `root_from_target` (position to 1e-6 m, orientation to
    /// 1e-6 rad), starting from `q0` and staying inside the position limits. Errors with
    /// `Unreachable` when no such configuration is found from this start.
    pub fn inverse_kinematics(
        &self,
        link: &str,
        root_from_target: &Isometry3<f64>,
        q0: &[f64],
    ) -> Result<Vec<f64>, RobotError> {
        self.check_dof(q0)?;
        let index = self.link_index(link)?;
        let limits = self.limits();
        let mut q = q0.to_vec();
        for (qi, l) in q.iter_mut().zip(&limits) {
            *qi = qi.clamp(l.lower, l.upper);
        }
        let (mut best, mut best_q, mut best_e) = (f64::INFINITY, q.clone(), Vector6::zeros());
        for _ in 0..500 {
            let (pose, jac) = self.jacobian_root_index(&q, index);
            let e = pose_error(&pose, root_from_target);
            if e.norm() < best {
                (best, best_q, best_e) = (e.norm(), q.clone(), e);
            }
            if e.fixed_rows::<3>(0).norm() < 1e-6 && e.fixed_rows::<3>(3).norm() < 1e-6 {
                return Ok(q);
            }
            let j = DMatrix::from_iterator(6, self.dof(), jac.iter().copied());
            // Levenberg-style damping: strong far away, vanishing near the solution.
            let lambda2 = 1e-9 + 1e-2 * e.norm_squared();
            let jjt = &j * j.transpose() + DMatrix::identity(6, 6) * lambda2;
            let Some(inv) = jjt.try_inverse() else { break };
            let dq = j.transpose() * inv * DVector::from_column_slice(e.as_slice());
            let step = dq.amax();
            let scale = if step > 0.3 { 0.3 / step } else { 1.0 };
            for i in 0..q.len() {
                q[i] = (q[i] + scale * dq[i]).clamp(limits[i].lower, limits[i].upper);
            }
        }
        Err(RobotError::Unreachable {
            link: link.to_string(),
            target: format!(
                "position ({:.3}, {:.3}, {:.3}) m",
                root_from_target.translation.x, root_from_target.translation.y, root_from_target.translation.z
            ),
            why: self.why_not_reached(index, &best_q, &best_e),
            residual: best,
        })
    }

    /// Why the search stopped short, from its closest configuration `q` (pose error `e`): a
    /// joint held at a limit, or the arm at the edge of its reach (its Jacobian singular there:
    /// stretched out, or two axes aligned), or neither (another start may find it).
    fn why_not_reached(&self, index: usize, q: &[f64], e: &Vector6<f64>) -> String {
        let off = format!(
            "{:.2} mm and {:.2}° away at best",
            1000.0 * e.fixed_rows::<3>(0).norm(),
            e.fixed_rows::<3>(3).norm().to_degrees()
        );
        let at_limit: Vec<&str> = self
            .movable_joints()
            .zip(q)
            .filter(|(j, &v)| v <= j.limits.lower + 1e-9 || v >= j.limits.upper - 1e-9)
            .map(|(j, _)| j.name.as_str())
            .collect();
        if !at_limit.is_empty() {
            return format!("joint(s) {} held at a position limit, {off}", at_limit.join(", "));
        }
        let (_, jac) = self.jacobian_root_index(q, index);
        let j = DMatrix::from_iterator(6, self.dof(), jac.iter().copied());
        let sv = j.singular_values();
        let smallest = sv.iter().copied().fold(f64::INFINITY, f64::min);
        if self.dof() >= 6 && smallest < 1e-3 * sv.max() {
            return format!("the arm is at the edge of its reach there (stretched out or two axes aligned), {off}");
        }
        format!("not found from this start, {off}")
    }
}
