//! The simulated world: the arm on its base, the cube, the table and an optional fixture, and
//! the scene the renderer draws from it.

use nalgebra::{Isometry3, Point3, Vector3};

use crate::render::{Material, Scene, SceneObject, Shape};
use crate::robot::{Chain, Geometry};
use crate::vision::tags::Tag;

/// Corners of the cube's top face in the cube frame, numbered as the README's "Frames and conventions" numbers them.
pub fn face_corners(size: f64) -> [Point3<f64>; 4] {
    square_corners(size, 1.0)
}

/// Corners of a square centred on the top face of a cube of side `size`, `fraction` of the
/// face's side (a tag's black square), numbered as the face's corners.
pub fn square_corners(size: f64, fraction: f64) -> [Point3<f64>; 4] {
    let (h, s) = (size / 2.0, size * fraction / 2.0);
    [Point3::new(-s, -s, h), Point3::new(s, -s, h), Point3::new(s, s, h), Point3::new(-s, s, h)]
}

/// The cube's features in its frame: the corners of its top face, or of its tag's black square,
/// numbered as the face's.
pub fn feature_corners(cube: &crate::scenario::CubeSection) -> [Point3<f64>; 4] {
    square_corners(cube.size_m, cube.feature_fraction())
}

/// The table: a slab whose top is z = `height` in world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    pub centre: Vector3<f64>,
    pub size: Vector3<f64>,
}

impl Default for Table {
    fn default() -> Self {
        Table { centre: Vector3::new(0.45, 0.0, -0.02), size: Vector3::new(1.4, 1.2, 0.04) }
    }
}

/// The target cube as the scene draws it.
pub fn cube_object(world_from_cube: Isometry3<f64>, size: f64) -> SceneObject {
    target_object(world_from_cube, size, None)
}

/// The target cube with a tag on its top face instead of the mark, when `tag` is given.
pub fn target_object(world_from_cube: Isometry3<f64>, size: f64, tag: Option<Tag>) -> SceneObject {
    SceneObject {
        world_from_object: world_from_cube,
        shape: Shape::Box { size: Vector3::repeat(size) },
        rgba: [1.0; 4],
        material: tag.map_or(Material::TargetCube, Material::TaggedCube),
    }
}

/// The table as a textured mesh: `image` on its top (and sides), tiled every `tile_m` along world
/// x and y (its rows downward along −y, as a photograph of it seen from above).
pub fn table_with_image(table: &Table, image: std::sync::Arc<crate::mesh::Texture>, tile_m: f64) -> SceneObject {
    let slab = crate::mesh::TriMesh::cuboid(table.size);
    let uvs = slab
        .positions()
        .iter()
        .map(|p| [((p[0] as f64 + table.centre.x) / tile_m) as f32, ((p[1] as f64 + table.centre.y) / tile_m) as f32])
        .collect();
    #[expect(clippy::expect_used, reason = "the cuboid's own vertices, one coordinate pair each")]
    let mesh = crate::mesh::TriMesh::textured(
        slab.positions().to_vec(),
        Some(slab.normals().to_vec()),
        Some(uvs),
        slab.triangles().to_vec(),
    )
    .expect("a box");
    SceneObject {
        world_from_object: Isometry3::translation(table.centre.x, table.centre.y, table.centre.z),
        shape: Shape::Mesh { mesh: std::sync::Arc::new(mesh), scale: Vector3::repeat(1.0), texture: Some(image) },
        rgba: [1.0; 4],
        material: Material::Plain,
    }
}

pub fn table_object(table: &Table) -> SceneObject {
    SceneObject {
        world_from_object: Isometry3::translation(table.centre.x, table.centre.y, table.centre.z),
        shape: Shape::Box { size: table.size },
        rgba: [0.52, 0.47, 0.42, 1.0],
        material: Material::Checker,
    }
}

/// Appends the arm's visual shapes at configuration `q` (with `world_from_base`) to a scene.
pub fn push_arm(scene: &mut Scene, chain: &Chain, q: &[f64], world_from_base: &Isometry3<f64>) {
    let names: Vec<String> = chain.link_names().map(str::to_string).collect();
    for (index, name) in names.iter().enumerate() {
        #[expect(clippy::expect_used, reason = "the name is one of the chain’s own links")]
        let visuals = chain.visuals(name).expect("own link");
        if visuals.is_empty() {
            continue;
        }
        let world_from_link = world_from_base * chain.forward_index(q, index);
        for v in visuals {
            let shape = match &v.geometry {
                &Geometry::Box { size } => Shape::Box { size },
                &Geometry::Cylinder { radius, length } => Shape::Cylinder { radius, length },
                &Geometry::Sphere { radius } => Shape::Sphere { radius },
                Geometry::Mesh { mesh, scale, texture, .. } => {
                    Shape::Mesh { mesh: mesh.clone(), scale: *scale, texture: texture.clone() }
                }
            };
            scene.objects.push(SceneObject {
                world_from_object: world_from_link * v.link_from_shape,
                shape,
                rgba: v.rgba,
                material: Material::Plain,
            });
        }
    }
}

/// An optical frame (x right, y down, z forward) at `eye` looking at `target`, with `up` (world)
/// pointing up in the image.
pub fn look_at(eye: &Point3<f64>, target: &Point3<f64>, up: &Vector3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let mut x = z.cross(up);
    if x.norm() < 1e-9 {
        x = z.cross(&Vector3::x());
    }
    let x = x.normalize();
    let y = z.cross(&x);
    let r = nalgebra::Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(nalgebra::Translation3::from(eye.coords), nalgebra::UnitQuaternion::from_rotation_matrix(&r))
}
