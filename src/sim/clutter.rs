//! Distractors on the table (`scene.clutter`): placed once per run from the seed, never on the
//! cube's path nor between the goal view's cameras and the cube's face, optionally sliding.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::world::{face_corners, Table};
use crate::camera::StereoRig;
use crate::render::depth::RayScene;
use crate::render::{Material, Scene, SceneObject, Shape};
use crate::scenario::{ClutterSection, Scenario};

/// One distractor: its shape and colour, where it stands at t = 0, and its slide.
#[derive(Debug, Clone, PartialEq)]
pub struct Distractor {
    pub shape: Shape,
    pub rgba: [f32; 4],
    pub world_from_object0: Isometry3<f64>,
    /// The slide's amplitude (world, horizontal), frequency (Hz) and phase (rad).
    pub slide: Option<(Vector3<f64>, f64, f64)>,
}

impl Distractor {
    pub fn object(&self, t: f64) -> SceneObject {
        let offset = match self.slide {
            Some((a, f, phase)) => a * (std::f64::consts::TAU * f * t + phase).sin(),
            None => Vector3::zeros(),
        };
        SceneObject {
            world_from_object: Isometry3::from_parts(
                Translation3::from(self.world_from_object0.translation.vector + offset),
                self.world_from_object0.rotation,
            ),
            shape: self.shape.clone(),
            rgba: self.rgba,
            material: Material::Plain,
        }
    }

    /// Its footprint's radius on the table.
    fn radius(&self) -> f64 {
        match &self.shape {
            Shape::Box { size } => 0.5 * (size.x * size.x + size.y * size.y).sqrt(),
            Shape::Cylinder { radius, .. } | Shape::Sphere { radius } => *radius,
            Shape::Mesh { .. } => 0.0,
        }
    }
}

/// Tries per distractor before the placement gives up.
const TRIES: usize = 400;

/// Places `c.count` distractors for `sc`, whose cameras at the goal view sit at
/// `cube_from_rig_goal` from the cube (`rig`: the true cameras). An error names how many fit.
pub fn place(
    sc: &Scenario,
    c: &ClutterSection,
    rig: &StereoRig,
    cube_from_rig_goal: &Isometry3<f64>,
) -> Result<Vec<Distractor>, String> {
    let mut rng =
        ChaCha8Rng::seed_from_u64(crate::camera::counter::mix64(sc.seed ^ c.seed.rotate_left(17) ^ 0xc1a7_7e25));
    let table = Table::default();
    let (tx, ty) = (table.size.x / 2.0 - 0.02, table.size.y / 2.0 - 0.02);
    // The cube's path and the goal view's cameras, sampled over the run.
    let times: Vec<f64> =
        (0..=((sc.duration_s / 0.1).ceil() as usize)).map(|k| (k as f64 * 0.1).min(sc.duration_s)).collect();
    let cube_half = 0.5 * sc.cube.size_m * std::f64::consts::SQRT_2;
    let path: Vec<Isometry3<f64>> = times.iter().map(|&t| sc.world_from_cube(t)).collect();
    let face = sc.cube.size_m;
    let sight_lines: Vec<(Point3<f64>, Point3<f64>)> = path
        .iter()
        .step_by(5)
        .flat_map(|cube| {
            let rig_pose = cube * cube_from_rig_goal;
            let eyes =
                [rig.rig_from_left(), rig.rig_from_right()].map(|e| rig_pose * Point3::from(e.translation.vector));
            let mut targets: Vec<Point3<f64>> = face_corners(face).iter().map(|p| cube * p).collect();
            targets.push(cube * Point3::new(0.0, 0.0, face / 2.0));
            eyes.into_iter().flat_map(move |e| targets.clone().into_iter().map(move |p| (e, p)))
        })
        .collect();
    let start = path[0].translation.vector;
    let mut placed: Vec<Distractor> = Vec::with_capacity(c.count);
    for _ in 0..c.count {
        let mut found = None;
        for _ in 0..TRIES {
            let d = draw(&mut rng, c, &start);
            let (x, y) = (d.world_from_object0.translation.x, d.world_from_object0.translation.y);
            let slide = d.slide.map_or(Vector3::zeros(), |s| s.0);
            let r = d.radius();
            let on_table = [-1.0, 1.0].iter().all(|s| {
                let (px, py) = (x + s * slide.x - table.centre.x, y + s * slide.y - table.centre.y);
                px.abs() + r <= tx && py.abs() + r <= ty
            });
            if !on_table {
                continue;
            }
            // Its slide, sampled: clear of the cube's path and of the others.
            let positions: Vec<Vector3<f64>> =
                times.iter().map(|&t| d.object(t).world_from_object.translation.vector).collect();
            let clear_of_cube = positions.iter().all(|p| {
                path.iter().all(|q| (p.xy() - q.translation.vector.xy()).norm() > r + cube_half + c.clearance_m)
            });
            let clear_of_others = placed.iter().all(|o| {
                times.iter().all(|&t| {
                    let (a, b) = (
                        d.object(t).world_from_object.translation.vector,
                        o.object(t).world_from_object.translation.vector,
                    );
                    (a.xy() - b.xy()).norm() > r + o.radius() + c.clearance_m
                })
            });
            if !(clear_of_cube && clear_of_others) {
                continue;
            }
            // Never between the goal view's cameras and the face, wherever it slides.
            let when: &[f64] = if d.slide.is_some() { &times } else { &[0.0] };
            let hides = when.iter().step_by(5).any(|&t| {
                let mut one = Scene::default();
                one.objects.push(d.object(t));
                let rays = RayScene::new(&one);
                sight_lines.iter().any(|(e, p)| {
                    let dir = p - e;
                    rays.first_hit(e, &dir).is_some_and(|hit| hit < 1.0)
                })
            });
            if hides {
                continue;
            }
            found = Some(d);
            break;
        }
        match found {
            Some(d) => placed.push(d),
            None => {
                return Err(format!(
                    "only {} of {} distractors fit within {} m of the cube, clear of its path and its goal view: \
                     widen scene.clutter.radius_m, make them smaller (scene.clutter.size_m) or fewer",
                    placed.len(),
                    c.count,
                    c.radius_m
                ))
            }
        }
    }
    Ok(placed)
}

/// One random distractor near `start`.
fn draw(rng: &mut ChaCha8Rng, c: &ClutterSection, start: &Vector3<f64>) -> Distractor {
    let size = rng.random_range(c.size_m[0]..=c.size_m[1]);
    let (shape, height) = match rng.random_range(0..3u32) {
        0 => {
            let s = Vector3::new(size, size * rng.random_range(0.4..=1.0), size * rng.random_range(0.3..=1.0));
            (Shape::Box { size: s }, s.z)
        }
        1 => {
            let length = size * rng.random_range(0.4..=1.2);
            (Shape::Cylinder { radius: size / 2.0, length }, length)
        }
        _ => (Shape::Sphere { radius: size / 2.0 }, size),
    };
    let a = rng.random_range(0.0..std::f64::consts::TAU);
    let d = c.radius_m * rng.random_range(0.0f64..1.0).sqrt();
    let yaw = rng.random_range(0.0..std::f64::consts::TAU);
    let at = Vector3::new(start.x + d * a.cos(), start.y + d * a.sin(), height / 2.0);
    let rgba = [rng.random_range(0.1..0.9), rng.random_range(0.1..0.9), rng.random_range(0.1..0.9), 1.0f32];
    let slide = (c.motion_m > 0.0).then(|| {
        let b = rng.random_range(0.0..std::f64::consts::TAU);
        (
            Vector3::new(b.cos(), b.sin(), 0.0) * c.motion_m,
            rng.random_range(0.05..0.2),
            rng.random_range(0.0..std::f64::consts::TAU),
        )
    });
    Distractor {
        shape,
        rgba,
        world_from_object0: Isometry3::from_parts(
            Translation3::from(at),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        ),
        slide,
    }
}
