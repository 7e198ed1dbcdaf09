//! The scene's lights when it gives them (`Scene::lights`): directional, point and spot lights
//! with a colour, an intensity and optionally a shadow, and each material's Blinn–Phong finish;
//! and the shadow maps' projections, fitted to what a view sees. The shading itself is
//! shaders/lighting.wgsl's (its header gives the formula).

use nalgebra::{Isometry3, Matrix4, Point3, Vector3};

use crate::camera::Intrinsics;

/// Where a light is and how it spreads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LightKind {
    /// From infinitely far: `toward` is the direction toward the light, world.
    Directional { toward: Vector3<f64> },
    /// From a point, falling off as 1/d².
    Point { position: Point3<f64> },
    /// A point light inside a cone about `axis` (away from the light): full within `inner_deg`
    /// of it, none beyond `outer_deg`, a smooth step between.
    Spot { position: Point3<f64>, axis: Vector3<f64>, inner_deg: f64, outer_deg: f64 },
}

/// One light.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    pub kind: LightKind,
    /// Linear RGB, multiplied by `intensity`.
    pub color: [f64; 3],
    /// The light on a surface facing it, in the renderer's units (a white surface facing a
    /// directional light of intensity 1 reflects level 1); for point and spot lights at 1 m.
    pub intensity: f64,
    /// Whether it casts shadows (a shadow map).
    pub shadows: bool,
}

/// A material's specular term (Blinn–Phong): k_s · max(n·h, 0)^α on top of its albedo's diffuse
/// term. The default has none: matte, as today's surfaces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finish {
    pub specular: f64,
    pub shininess: f64,
}

impl Default for Finish {
    fn default() -> Self {
        Finish { specular: 0.0, shininess: 1.0 }
    }
}

/// Lights at most, and of them with shadows.
pub const MAX_LIGHTS: usize = 8;
pub const MAX_SHADOWED: usize = 4;

/// The points of the world a view can see shadows on: where its image's border rays (the four
/// corners and the edges' midpoints) meet the planes z = 0 and z = `z_top` (the receivers' range
/// of heights), within `reach` m of the camera, with the camera's centre (the near end of rays
/// that rise or never reach the planes).
pub fn view_footprint(
    camera: &Intrinsics,
    world_from_camera: &Isometry3<f64>,
    z_top: f64,
    reach: f64,
) -> Vec<Point3<f64>> {
    let eye = Point3::from(world_from_camera.translation.vector);
    let (w, h) = (camera.width as f64, camera.height as f64);
    let mut out = vec![eye];
    for (u, v) in [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 0.5), (1.0, 1.0), (0.5, 1.0), (0.0, 1.0), (0.0, 0.5)] {
        let ray = Vector3::new((u * w - 0.5 - camera.cx) / camera.fx, (v * h - 0.5 - camera.cy) / camera.fy, 1.0);
        let d = (world_from_camera.rotation * ray).normalize();
        for z in [0.0, z_top] {
            let t = if d.z.abs() > 1e-9 { (z - eye.z) / d.z } else { f64::INFINITY };
            let t = if t > 0.0 { t.min(reach) } else { reach };
            out.push(eye + d * t);
        }
    }
    out
}

/// The shadow map's projection (clip from world, depth 0..1) of `light` that covers the
/// `receivers` (a view's footprint) and every `caster` between them and the light:
/// orthographic along a directional light, a perspective from a point or spot light aimed at
/// the receivers; with its texel size (m, or m per m of distance for a perspective) at `size`
/// texels across. None for a light that cannot cast a shadow onto them (a point light among
/// them, a receiver behind it).
pub fn shadow_projection(
    light: &LightKind,
    receivers: &[Point3<f64>],
    casters: &[Point3<f64>],
    size: u32,
) -> Option<(Matrix4<f64>, f64)> {
    let centre = Point3::from(receivers.iter().map(|p| p.coords).sum::<Vector3<f64>>() / receivers.len() as f64);
    match *light {
        LightKind::Directional { toward } => {
            let dir = -toward.normalize();
            let eye = centre - dir * 10.0;
            let view = Isometry3::look_at_rh(&eye, &centre, &up_for(&dir));
            let (mut lo, mut hi) = (Vector3::repeat(f64::MAX), Vector3::repeat(f64::MIN));
            for p in receivers {
                let q = view * p;
                lo = lo.inf(&q.coords);
                hi = hi.sup(&q.coords);
            }
            // Depth: every caster in front of the receivers (toward the light), in the box's
            // cross-section or not (a generous slab costs precision only).
            let (mut near, mut far) = (-hi.z, -lo.z);
            for p in casters {
                let z = -(view * p).z;
                near = near.min(z);
                far = far.max(z);
            }
            let margin = 0.02 * (hi.x - lo.x).max(hi.y - lo.y) + 1e-3;
            let (l, r, b, t) = (lo.x - margin, hi.x + margin, lo.y - margin, hi.y + margin);
            let (n, f) = (near - 0.05, far + 0.05);
            // Right-handed view space looking down −z; depth 0 at n, 1 at f.
            let proj = Matrix4::new(
                2.0 / (r - l),
                0.0,
                0.0,
                -(r + l) / (r - l),
                0.0,
                2.0 / (t - b),
                0.0,
                -(t + b) / (t - b),
                0.0,
                0.0,
                -1.0 / (f - n),
                -n / (f - n),
                0.0,
                0.0,
                0.0,
                1.0,
            );
            let texel = (r - l).max(t - b) / size as f64;
            Some((proj * view.to_homogeneous(), texel))
        }
        LightKind::Point { position } | LightKind::Spot { position, .. } => {
            let axis = (centre - position).try_normalize(1e-9)?;
            let view = Isometry3::look_at_rh(&position, &centre, &up_for(&axis));
            let mut tan: f64 = 0.0;
            let mut far: f64 = 0.0;
            for p in receivers {
                let q = view * p;
                if -q.z <= 1e-3 {
                    return None;
                }
                tan = tan.max(q.x.abs() / -q.z).max(q.y.abs() / -q.z);
                far = far.max(-q.z);
            }
            if tan > 6.0 {
                return None; // wider than 160°: the light lies among what it lights
            }
            let mut near = f64::MAX;
            for p in casters.iter().chain(receivers) {
                let z = -(view * p).z;
                if z > 1e-3 {
                    near = near.min(z);
                }
            }
            let (n, f) = ((0.9 * near).max(0.01), 1.05 * far + 0.01);
            let s = 1.0 / (tan * 1.02 + 1e-3);
            let proj = Matrix4::new(
                s,
                0.0,
                0.0,
                0.0,
                0.0,
                s,
                0.0,
                0.0,
                0.0,
                0.0,
                f / (n - f),
                n * f / (n - f),
                0.0,
                0.0,
                -1.0,
                0.0,
            );
            let texel = 2.0 / (s * size as f64);
            Some((proj * view.to_homogeneous(), texel))
        }
    }
}

fn up_for(dir: &Vector3<f64>) -> Vector3<f64> {
    if dir.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clip(m: &Matrix4<f64>, p: &Point3<f64>) -> Vector3<f64> {
        let c = m * p.to_homogeneous();
        Vector3::new(c.x / c.w, c.y / c.w, c.z / c.w)
    }

    #[test]
    fn a_shadow_projection_holds_its_receivers_and_casters_in_its_volume() {
        let receivers: Vec<Point3<f64>> =
            [(0.3, -0.2, 0.0), (0.7, -0.2, 0.0), (0.7, 0.2, 0.0), (0.3, 0.2, 0.0), (0.5, 0.0, 0.05)]
                .iter()
                .map(|&(x, y, z)| Point3::new(x, y, z))
                .collect();
        let casters = vec![Point3::new(0.5, 0.0, 0.6), Point3::new(0.45, 0.05, 0.3)];
        for light in [
            LightKind::Directional { toward: Vector3::new(0.3, -0.4, 1.0) },
            LightKind::Point { position: Point3::new(0.4, 0.3, 1.2) },
            LightKind::Spot {
                position: Point3::new(0.4, 0.3, 1.2),
                axis: -Vector3::z(),
                inner_deg: 20.0,
                outer_deg: 30.0,
            },
        ] {
            let (m, texel) = shadow_projection(&light, &receivers, &casters, 2048).unwrap();
            assert!(texel > 0.0 && texel < 1e-3, "{light:?}: texel {texel}");
            // Every receiver inside the map; every caster within its depth range (one beside
            // the receivers' column casts nothing on them, and may lie outside the map).
            for p in &receivers {
                let c = clip(&m, p);
                assert!(c.x.abs() <= 1.0 && c.y.abs() <= 1.0 && (0.0..=1.0).contains(&c.z), "{light:?}: {p} → {c}");
            }
            for p in &casters {
                let c = clip(&m, p);
                assert!((0.0..=1.0).contains(&c.z), "{light:?}: {p} → {c}");
            }
            // A caster lies nearer the light than the receiver it shades.
            let below = Point3::new(0.5, 0.0, 0.0);
            assert!(
                clip(&m, &casters[0]).z < clip(&m, &below).z + 1e-9 || matches!(light, LightKind::Directional { .. })
            );
        }
        // A point light among its receivers casts no usable map.
        for at in [Point3::new(0.5, 0.0, 0.01), Point3::new(0.45, 0.05, 0.02)] {
            let among = LightKind::Point { position: at };
            assert!(shadow_projection(&among, &receivers, &casters, 1024).is_none(), "{at}");
        }
    }
}
