//! From a twist to joint velocities: damped least squares on the Jacobian of the frame
//! the twist belongs to, then a position-limit guard, the velocity limits and the acceleration
//! limits, each applied by scaling (so the direction of the motion is kept).

use crate::setting::InvalidSetting;
use nalgebra::{DMatrix, DVector, Matrix6xX, Vector6};

use crate::robot::JointLimits;

/// Tuning of the joint-space mapping.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct JointConfig {
    /// Below this smallest singular value the damping grows (Nakamura–Hanafusa).
    pub singular_threshold: f64,
    /// Damping factor μ at a singularity.
    pub max_damping: f64,
    /// Joints decelerate to stop this far (rad or m) inside their position limits.
    pub position_margin: f64,
    /// Fraction of the URDF velocity limit that commands may use (1 = the full limit).
    pub velocity_scale: f64,
    /// Cartesian limits on the commanded twist, m/s and rad/s (the PRBT's vendor allows 1 and
    /// 1.57); a larger twist is scaled down whole, keeping its direction.
    pub max_linear_speed: f64,
    pub max_angular_speed: f64,
}

impl Default for JointConfig {
    fn default() -> Self {
        JointConfig {
            singular_threshold: 0.04,
            max_damping: 0.04,
            position_margin: 0.05,
            velocity_scale: 1.0,
            max_linear_speed: 0.25,
            max_angular_speed: 1.57,
        }
    }
}

impl JointConfig {
    /// Checks every value: Err((key under `robot.joints`, value, what is allowed)). A speed limit
    /// must be positive (a negative one would turn the twist around), and the velocity scale at
    /// most 1 (no setting lets a joint exceed its description's limit).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let checks: [(&str, f64, bool, &str); 6] = [
            (
                "singular_threshold",
                self.singular_threshold,
                self.singular_threshold > 0.0 && self.singular_threshold <= 1.0,
                "must lie in (0, 1]",
            ),
            ("max_damping", self.max_damping, (0.0..=1.0).contains(&self.max_damping), "must lie in [0, 1]"),
            (
                "position_margin",
                self.position_margin,
                (0.0..0.5).contains(&self.position_margin),
                "must lie in [0, 0.5) rad",
            ),
            (
                "velocity_scale",
                self.velocity_scale,
                self.velocity_scale > 0.0 && self.velocity_scale <= 1.0,
                "must lie in (0, 1]: a fraction of the description's velocity limit, never more",
            ),
            (
                "max_linear_speed",
                self.max_linear_speed,
                self.max_linear_speed > 0.0 && self.max_linear_speed.is_finite(),
                "must be a positive speed in m/s",
            ),
            (
                "max_angular_speed",
                self.max_angular_speed,
                self.max_angular_speed > 0.0 && self.max_angular_speed.is_finite(),
                "must be a positive speed in rad/s",
            ),
        ];
        for (key, value, ok, message) in checks {
            if !ok {
                return Err(InvalidSetting::new(key, value, message));
            }
        }
        Ok(())
    }
}

/// Scales a twist (v, ω) down, whole, so that |v| ≤ `max_linear` and |ω| ≤ `max_angular`.
pub fn saturate_twist(twist: &Vector6<f64>, max_linear: f64, max_angular: f64) -> Vector6<f64> {
    // The norm of a vector whose components are near f64::MAX, without its square overflowing
    // to ∞ (which would scale the twist to zero: the rig would stand still, not move at its limit).
    let norm = |x: nalgebra::VectorView3<f64, nalgebra::U1, nalgebra::U6>| {
        let (plain, m) = (x.norm(), x.amax());
        if plain.is_finite() || !m.is_finite() {
            plain
        } else {
            m * (x / m).norm()
        }
    };
    let v = norm(twist.fixed_rows::<3>(0));
    let w = norm(twist.fixed_rows::<3>(3));
    let mut scale: f64 = 1.0;
    if v > max_linear {
        scale = scale.min(max_linear / v);
    }
    if w > max_angular {
        scale = scale.min(max_angular / w);
    }
    twist * scale
}

/// The SVD with nalgebra's own tolerance (5 ε, as `svd()` uses) and an iteration bound (its default has none, and spins
/// forever on some inputs): None when it does not converge.
pub fn bounded_svd(m: DMatrix<f64>) -> Option<nalgebra::SVD<f64, nalgebra::Dyn, nalgebra::Dyn>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    nalgebra::SVD::try_new(m, true, true, 5.0 * f64::EPSILON, 10_000)
}

/// Damped least-squares inverse: q̇ = Jᵀ(JJᵀ + μ²I)⁻¹·twist, μ growing smoothly as the smallest
/// singular value falls below the threshold.
pub fn damped_inverse(jac: &Matrix6xX<f64>, twist: &Vector6<f64>, cfg: &JointConfig) -> (DVector<f64>, f64) {
    let j = DMatrix::from_iterator(6, jac.ncols(), jac.iter().copied());
    // A non-finite Jacobian or twist (or an SVD that does not converge) commands no motion: the
    // arm stops rather than the solver spinning on NaN.
    if !(j.iter().all(|v| v.is_finite()) && twist.iter().all(|v| v.is_finite())) {
        return (DVector::zeros(jac.ncols()), f64::NAN);
    }
    let Some(svd) = bounded_svd(j) else {
        return (DVector::zeros(jac.ncols()), f64::NAN);
    };
    let sigma_min = svd.singular_values.min();
    let eps = cfg.singular_threshold;
    let mu2 = if sigma_min >= eps { 0.0 } else { (1.0 - (sigma_min / eps).powi(2)) * cfg.max_damping.powi(2) };
    #[expect(clippy::unwrap_used, reason = "the SVD was computed with both U and Vᵀ")]
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let t = DVector::from_iterator(6, twist.iter().copied());
    let ut = u.transpose() * t;
    let mut dq = DVector::zeros(jac.ncols());
    for (k, &s) in svd.singular_values.iter().enumerate() {
        let f = s / (s * s + mu2);
        if f.is_finite() && s > 1e-12 {
            dq += vt.row(k).transpose() * (f * ut[k]);
        }
    }
    (dq, sigma_min)
}

/// Applies the limits to a desired joint velocity, given the current positions `q` and the last
/// commanded velocity `dq_prev`, for a control period `dt`.
///
/// 1. Position guard: a joint moving toward a limit may go no faster than lets it stop, within its
///    acceleration limit, `position_margin` inside the limit; the whole vector is scaled.
/// 2. Velocity limits: the whole vector is scaled so that no |q̇_i| exceeds its limit.
/// 3. Acceleration limits: the change from `dq_prev` is scaled so that no |Δq̇_i| exceeds a_i·dt.
pub fn limit(
    q: &[f64],
    dq_desired: &DVector<f64>,
    dq_prev: &DVector<f64>,
    limits: &[JointLimits],
    dt: f64,
    cfg: &JointConfig,
) -> (DVector<f64>, f64) {
    let mut dq = dq_desired.clone();
    let mut scale: f64 = 1.0;
    for (i, l) in limits.iter().enumerate() {
        let v = dq[i];
        let room = if v > 0.0 { l.upper - cfg.position_margin - q[i] } else { q[i] - (l.lower + cfg.position_margin) };
        if v != 0.0 && room.is_finite() {
            // The fastest speed from which the joint still stops inside the margin, braking at
            // its acceleration limit after one more period at that speed (discrete time).
            let ad = l.acceleration * dt;
            let vmax = (-ad + (ad * ad + 2.0 * l.acceleration * room.max(0.0)).sqrt()).max(0.0);
            if v.abs() > vmax {
                scale = scale.min(vmax / v.abs());
            }
        }
        let vlim = l.velocity * cfg.velocity_scale;
        if v.abs() > vlim {
            scale = scale.min(vlim / v.abs());
        }
    }
    dq *= scale;
    let change = &dq - dq_prev;
    let mut alpha: f64 = 1.0;
    for (i, l) in limits.iter().enumerate() {
        let max_change = l.acceleration * dt;
        if change[i].abs() > max_change {
            alpha = alpha.min(max_change / change[i].abs());
        }
    }
    let out = dq_prev + change * alpha;
    (out, scale * alpha)
}
