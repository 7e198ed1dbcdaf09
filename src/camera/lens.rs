//! The lens as a radiometer: how much light reaches a pixel (the f-number, the pixel's area,
//! the fall-off towards the corners) and how far out of focus a depth is (the thin lens's
//! circle of confusion). Pure math.

use serde::{Deserialize, Serialize};

use super::Intrinsics;
use crate::setting::InvalidSetting;

/// Photons per second, per square metre, per lux, of light at 555 nm: 1 lx = 1/683 W/m² there,
/// and a photon carries h·c/λ = 3.579e-19 J.
pub const PHOTONS_PER_LUX_M2_S: f64 = 1.0 / 683.0 / (6.626_070_15e-34 * 299_792_458.0 / 555e-9);

/// The photons per second a pixel `pixel_pitch_um` wide receives on the optical axis from a
/// white Lambertian surface lit by `illuminance_lux`, through a lens at `f_number`: the image
/// plane's illuminance is E·ρ/(4N²) for a surface of reflectance ρ (the camera far from it
/// against the focal length, the lens transmitting everything).
pub fn photons_per_s(illuminance_lux: f64, f_number: f64, pixel_pitch_um: f64) -> f64 {
    let area = (pixel_pitch_um * 1e-6).powi(2);
    illuminance_lux / (4.0 * f_number * f_number) * area * PHOTONS_PER_LUX_M2_S
}

/// How the light falls off away from the principal point.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Vignetting {
    /// None (the default).
    #[default]
    None,
    /// The natural fall-off of a thin lens, cos⁴θ, θ the angle of the pixel's ray to the axis.
    Cos4,
    /// A measured polynomial in the ray's r² = tan²θ: 1 + a₁r² + a₂r⁴ + a₃r⁶.
    Polynomial([f64; 3]),
}

impl Vignetting {
    /// The relative illumination at pixel centre (u, v) of camera `c` (1 on the axis).
    pub fn at(&self, c: &Intrinsics, u: f64, v: f64) -> f64 {
        let x = (u - c.cx) / c.fx;
        let y = (v - c.cy) / c.fy;
        let r2 = x * x + y * y;
        match self {
            Vignetting::None => 1.0,
            Vignetting::Cos4 => 1.0 / (1.0 + r2).powi(2),
            Vignetting::Polynomial([a1, a2, a3]) => 1.0 + r2 * (a1 + r2 * (a2 + r2 * a3)),
        }
    }

    pub fn is_none(&self) -> bool {
        *self == Vignetting::None
    }

    /// The fall-off stays within (0, 1.5] over the image of `c` (checked at its corners and
    /// edge middles, where a polynomial's extremes over the image lie for sensible
    /// coefficients, and along its diagonal).
    pub fn validate(&self, c: &Intrinsics) -> Result<(), InvalidSetting> {
        let (w, h) = (c.width as f64, c.height as f64);
        for k in 0..=32 {
            let f = k as f64 / 32.0;
            for (u, v) in [(f * w, f * h), (f * w, 0.0), (0.0, f * h), (f * w, h), (w, f * h)] {
                let a = self.at(c, u, v);
                if !(a > 0.0 && a <= 1.5) {
                    return Err(InvalidSetting::new(
                        "camera.vignetting",
                        format!("{self:?}"),
                        format!("gives a relative illumination of {a:.3} at pixel ({u:.0}, {v:.0}): it must stay within (0, 1.5]"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// The diameter of a thin lens's circle of confusion on the sensor, pixels, for a point at depth
/// `z` m when the lens of focal length `fx` px (at `pixel_pitch_um`) and `f_number` is focused at
/// `focus_m`: c = A · f/(s − f) · |z − s|/z, with the aperture A = f/N and f in metres.
pub fn circle_of_confusion_px(z: f64, focus_m: f64, fx: f64, f_number: f64, pixel_pitch_um: f64) -> f64 {
    let pitch = pixel_pitch_um * 1e-6;
    let f = fx * pitch;
    let aperture = f / f_number;
    aperture * f / (focus_m - f) * (z - focus_m).abs() / z / pitch
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn photon_flux_from_its_definition() {
        // 1 lx at 555 nm is 1/683 W/m²: 4.09e15 photons/s/m².
        assert!((PHOTONS_PER_LUX_M2_S / 4.0906e15 - 1.0).abs() < 1e-3, "{PHOTONS_PER_LUX_M2_S}");
        // 1000 lx at f/4 on 5 µm: 1000/64 lx · 25e-12 m² · 4.09e15 = 1.598e6 photons/s.
        assert!((photons_per_s(1000.0, 4.0, 5.0) / 1.598e6 - 1.0).abs() < 1e-3);
    }

    #[test]
    fn cos4_on_the_axis_and_at_45_degrees() {
        let c = Intrinsics::default();
        assert_eq!(Vignetting::Cos4.at(&c, c.cx, c.cy), 1.0);
        // tan θ = 1: cos⁴ 45° = 1/4.
        assert!((Vignetting::Cos4.at(&c, c.cx + c.fx, c.cy) - 0.25).abs() < 1e-12);
        assert!(Vignetting::Polynomial([-0.3, 0.0, 0.0]).validate(&c).is_ok());
        assert!(Vignetting::Polynomial([-5.0, 0.0, 0.0]).validate(&c).is_err());
    }

    #[test]
    fn the_circle_of_confusion_vanishes_at_focus_and_grows_away_from_it() {
        assert_eq!(circle_of_confusion_px(0.3, 0.3, 600.0, 2.0, 5.0), 0.0);
        // f = 3 mm, A = 1.5 mm, s = 0.3 m, z = 0.15 m: 1.5e-3 · 3e-3/0.297 · (0.15/0.15) = 15.15 µm.
        let c = circle_of_confusion_px(0.15, 0.3, 600.0, 2.0, 5.0);
        assert!((c - 1.515_151_5e-5 / 5e-6).abs() < 1e-6, "{c}");
        // Twice as far as the focus: |z − s|/z = 1/2.
        let far = circle_of_confusion_px(0.6, 0.3, 600.0, 2.0, 5.0);
        assert!((far - c / 2.0).abs() < 1e-9, "{far}");
    }
}

/// The largest defocus blur radius rendered, px (a wider circle of confusion is cut to it).
pub const MAX_DEFOCUS_RADIUS_PX: f32 = 24.0;

/// Defocus of a `width × height` image of levels in linear light: each pixel becomes the mean
/// over the disc of its own circle of confusion (`radius_px` of its depth, metres; 0 depth:
/// nothing there, in focus), the disc's rim weighted by the part of each pixel inside it (a
/// gather, exact for a surface of one depth, as a plane's local patch is). Radii are cut to
/// [`MAX_DEFOCUS_RADIUS_PX`].
pub fn defocus(levels: &[f32], depth: &[f32], width: usize, height: usize, radius_px: impl Fn(f32) -> f32) -> Vec<f32> {
    let mut out = levels.to_vec();
    for y in 0..height {
        for x in 0..width {
            let z = depth[y * width + x];
            if z <= 0.0 {
                continue;
            }
            let r = radius_px(z).min(MAX_DEFOCUS_RADIUS_PX);
            if r < 0.5 {
                continue;
            }
            let reach = (r + 0.5).ceil() as i64;
            let (mut sum, mut weight) = (0.0f32, 0.0f32);
            for dy in -reach..=reach {
                let yy = (y as i64 + dy).clamp(0, height as i64 - 1) as usize;
                for dx in -reach..=reach {
                    let d = ((dx * dx + dy * dy) as f32).sqrt();
                    let w = (r + 0.5 - d).clamp(0.0, 1.0);
                    if w > 0.0 {
                        let xx = (x as i64 + dx).clamp(0, width as i64 - 1) as usize;
                        sum += w * levels[yy * width + xx];
                        weight += w;
                    }
                }
            }
            out[y * width + x] = sum / weight;
        }
    }
    out
}

/// How the lens is focused (`camera.focus_distance_m`): the circle of confusion's radius at a
/// depth, px.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Focus {
    pub distance_m: f64,
    pub fx: f64,
    pub f_number: f64,
    pub pixel_pitch_um: f64,
}

impl Focus {
    /// The blur radius (half the circle of confusion's diameter) at depth `z` m, px.
    pub fn radius_px(&self, z: f64) -> f64 {
        0.5 * circle_of_confusion_px(z, self.distance_m, self.fx, self.f_number, self.pixel_pitch_um)
    }
}
