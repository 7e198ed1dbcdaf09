use std::sync::Arc;

use nalgebra::{Isometry3, Vector3};

use super::light::{Finish, Light};
use crate::mesh::{Texture, TriMesh};

/// A shape in its object frame: a simple one centred on the origin (cylinders along z), or a
/// triangle mesh scaled along its own axes, with the texture its coordinates index (each
/// uploaded to the device the first time a renderer draws it, and kept there).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Box { size: Vector3<f64> },
    Cylinder { radius: f64, length: f64 },
    Sphere { radius: f64 },
    Mesh { mesh: Arc<TriMesh>, scale: Vector3<f64>, texture: Option<Arc<Texture>> },
}

/// How a surface is coloured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Material {
    /// The object's colour, lit.
    Plain,
    /// The target cube: faces shaded apart, a uniformly bright top face (+z) with a
    /// dark square mark near corner 0. Only for `Shape::Box`.
    TargetCube,
    /// The target cube with a tag on its top face instead of the mark (`vision::tags::Tag`:
    /// centred, its top-left corner toward the face's corner 0), printed in the mark's ink.
    TaggedCube(crate::vision::tags::Tag),
    /// A 5 cm checker over the object's colour (the table).
    Checker,
}

/// One object to draw.
#[derive(Debug, Clone, PartialEq)]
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
    /// The scene's own lights. None (the default): the single light `light_toward`, without
    /// shadows, the target's top face lit alike from every pose. With lights, every surface is
    /// lit per pixel by them (shadows, highlights), plus `ambient` of white light.
    pub lights: Vec<Light>,
    /// The finish of each kind of material (with lights only).
    pub finishes: Finishes,
    /// The shadow maps' size, texels each way.
    pub shadow_map_px: u32,
    /// The table's surface: the 5 cm checker (the default) or a procedural texture over its
    /// colour, `texture_scale_m` its feature size.
    pub table_texture: TableTexture,
    pub texture_scale_m: f64,
}

/// A table's surface pattern (shaders/scene.wgsl: `table_pattern`), multiplying its albedo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TableTexture {
    /// The 5 cm checker, its odd squares at 80 %.
    #[default]
    Checker,
    /// Wood: growth rings (about `scale` apart) bent by noise, between 70 % and 105 %.
    Wood,
    /// Smooth value noise of two octaves, `scale` across, between 60 % and 110 %.
    Noise,
    /// Speckle: a fifth of the cells (`scale` / 10 across) dark (35 %), the rest within ±8 %.
    Speckle,
}

impl TableTexture {
    /// Its number in the shaders (0: the checker).
    pub fn code(self) -> f32 {
        match self {
            TableTexture::Checker => 0.0,
            TableTexture::Wood => 1.0,
            TableTexture::Noise => 2.0,
            TableTexture::Speckle => 3.0,
        }
    }
}

/// The finish of each kind of material: the arm and other plain objects, the target, the table.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Finishes {
    pub plain: Finish,
    pub target: Finish,
    pub table: Finish,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            objects: Vec::new(),
            background: [0.12, 0.13, 0.15],
            light_toward: Vector3::new(0.3, -0.4, 1.0),
            ambient: 0.45,
            lights: Vec::new(),
            finishes: Finishes::default(),
            shadow_map_px: 1024,
            table_texture: TableTexture::Checker,
            texture_scale_m: 0.05,
        }
    }
}

/// The target cube's face albedos (linear RGB), by outward normal in the cube frame:
/// +z (the top face, drawn unlit), −z, +x, −x, +y, −y. Keep in step with `target_albedo` in
/// shaders/scene.wgsl (the near-plane fallback); a test compares both paths.
pub const TARGET_ALBEDO: [[f64; 3]; 6] = [
    [0.97, 0.97, 0.97],
    [0.15, 0.15, 0.15],
    [0.42, 0.20, 0.18],
    [0.20, 0.38, 0.22],
    [0.22, 0.25, 0.45],
    [0.40, 0.38, 0.15],
];

/// The mark on the top face, in unit-cube coordinates: a square of half-size `TARGET_MARK_HALF`
/// centred at (`TARGET_MARK_CENTRE`, `TARGET_MARK_CENTRE`), a quarter of the diagonal from corner 0:
/// the mark the detector looks for (`vision::corners::MARK_CENTRE`, `MARK_HALF`).
pub const TARGET_MARK_CENTRE: f64 = crate::vision::corners::MARK_CENTRE;
pub const TARGET_MARK_HALF: f64 = crate::vision::corners::MARK_HALF;
pub const TARGET_MARK_ALBEDO: [f64; 3] = [0.08, 0.08, 0.08];
