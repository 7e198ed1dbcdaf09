use nalgebra::{Isometry3, Vector3};

/// A simple shape, centred on its object frame (cylinders along z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Box { size: Vector3<f64> },
    Cylinder { radius: f64, length: f64 },
    Sphere { radius: f64 },
}

/// How a surface is coloured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// The object's colour, lit.
    Plain,
    /// The target cube (SPEC §3b): faces shaded apart, a uniformly bright top face (+z) with a
    /// dark square mark near corner 0. Only for `Shape::Box`.
    TargetCube,
    /// A 5 cm checker over the object's colour (the table).
    Checker,
}

/// One object to draw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneObject {
    pub world_from_object: Isometry3<f64>,
    pub shape: Shape,
    pub rgba: [f32; 4],
    pub material: Material,
}

/// Everything a frame draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub objects: Vec<SceneObject>,
    pub background: [f64; 3],
    /// Direction toward the light, in world.
    pub light_toward: Vector3<f64>,
    /// Fraction of ambient light in 0..1.
    pub ambient: f64,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            objects: Vec::new(),
            background: [0.12, 0.13, 0.15],
            light_toward: Vector3::new(0.3, -0.4, 1.0),
            ambient: 0.45,
        }
    }
}
