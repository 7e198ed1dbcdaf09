//! URDF to [`Chain`]: the only place in the crate that touches `urdf_rs` types.
//!
//! Mesh visuals are read through [`super::meshes`] (found, limited, cached); the kinematics
//! never depend on them.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use super::chain::{Chain, Geometry, JointKind, JointLimits, JointSpec, LinkSpec, Visual};
use super::error::RobotError;
use super::meshes::{self, Budget, Files, MeshOptions, MeshProblem};
use super::warning::{Warning, WarningKind};

/// A robot description as read: the chain, and what the reader let pass with a warning (a
/// missing mesh under [`MeshOptions::allow_missing`]).
#[derive(Debug, Clone)]
pub struct Loaded {
    pub chain: Chain,
    pub warnings: Vec<Warning>,
}

/// The most links (and joints) a robot description may have.
pub const MAX_LINKS: usize = 256;

/// Reads a URDF file into a chain, its meshes relative to the file's folder (and found as
/// `options` says). `acceleration_limit` applies to every movable joint.
pub fn load(path: &Path, acceleration_limit: f64, options: &MeshOptions) -> Result<Loaded, RobotError> {
    let name = path.display().to_string();
    let text = crate::files::read_text(path, "a robot description", 16 << 20)
        .map_err(|source| RobotError::Io { path: name.clone(), source })?;
    let folder = path.parent();
    read(&text, &name, acceleration_limit, Files::Disk { urdf_folder: folder }, options)
}

/// Parses URDF text; `source` names it in errors (a path, or "built-in PRBT"). Relative mesh
/// paths are relative to the working directory; a missing mesh is an error.
pub fn parse(text: &str, source: &str, acceleration_limit: f64) -> Result<Chain, RobotError> {
    read(text, source, acceleration_limit, Files::Disk { urdf_folder: None }, &MeshOptions::default()).map(|l| l.chain)
}

fn read(
    text: &str,
    source: &str,
    acceleration_limit: f64,
    files: Files,
    options: &MeshOptions,
) -> Result<Loaded, RobotError> {
    // The parser recurses once per level of nesting: a document nested thousands deep would
    // overflow the stack (and kill a Python interpreter or a sweep's worker with it).
    if let Some(problem) = crate::files::xml_nesting_problem(text.as_bytes(), crate::files::MAX_XML_DEPTH) {
        return Err(RobotError::Parse { path: source.to_string(), message: problem });
    }
    let robot = urdf_rs::read_from_string(text)
        .map_err(|e| RobotError::Parse { path: source.to_string(), message: e.to_string() })?;
    // The chain's paths from the root cost links × depth: a description of a serial arm has tens
    // of links, not thousands.
    if robot.links.len() > MAX_LINKS || robot.joints.len() > MAX_LINKS {
        return Err(RobotError::Structure {
            path: source.to_string(),
            message: format!(
                "{} links and {} joints: a description of at most {MAX_LINKS} of each is read",
                robot.links.len(),
                robot.joints.len()
            ),
        });
    }
    // A name given twice makes the tree ambiguous (which 'l2' is a joint's child?): refused by
    // name, before the tree is built and an error would name a symptom instead.
    for (what, names) in [
        ("link", robot.links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>()),
        ("joint", robot.joints.iter().map(|j| j.name.as_str()).collect()),
    ] {
        let mut seen = std::collections::HashSet::new();
        if let Some(twice) = names.into_iter().find(|n| !seen.insert(*n)) {
            return Err(RobotError::Structure {
                path: source.to_string(),
                message: format!("two {what}s are named '{twice}': every {what} needs a name of its own"),
            });
        }
    }
    let colors: HashMap<String, [f32; 4]> =
        robot.materials.iter().filter_map(|m| m.color.as_ref().map(|c| (m.name.clone(), rgba(&c.rgba.0)))).collect();
    let textures: HashMap<String, String> = robot
        .materials
        .iter()
        .filter_map(|m| m.texture.as_ref().map(|t| (m.name.clone(), t.filename.clone())))
        .collect();
    let mut budget = Budget::default();
    let mut warnings = Vec::new();
    let mut links = Vec::with_capacity(robot.links.len());
    for l in &robot.links {
        let mut visuals = Vec::new();
        for v in &l.visual {
            let named = Named { colors: &colors, textures: &textures };
            let mut notes = Vec::new();
            let result = visual(v, &named, files, options, &mut budget, &mut notes);
            let warn = |kind| Warning { source: source.to_string(), link: l.name.clone(), kind };
            warnings.extend(notes.into_iter().map(warn));
            match result {
                Ok(mut vs) => visuals.append(&mut vs),
                Err(MeshProblem::Missing(m)) if options.allow_missing => {
                    warnings.push(warn(WarningKind::MeshMissing { message: m.to_string() }));
                }
                Err(MeshProblem::Missing(m)) => {
                    return Err(RobotError::Mesh {
                        path: source.to_string(),
                        link: l.name.clone(),
                        message: format!("{m} (robot.allow_missing_meshes = true draws the arm without it)"),
                    })
                }
                Err(MeshProblem::Bad(m)) => {
                    return Err(RobotError::Mesh { path: source.to_string(), link: l.name.clone(), message: m })
                }
            }
        }
        links.push(LinkSpec { name: l.name.clone(), visuals });
    }
    let mut joints = Vec::with_capacity(robot.joints.len());
    for j in &robot.joints {
        // An error in a joint's values names the line of its <joint> element.
        let located = match joint_line(text, &j.name) {
            Some(line) => format!("{source}, line {line}"),
            None => source.to_string(),
        };
        joints.push(joint(j, &located, acceleration_limit)?);
    }
    Ok(Loaded { chain: Chain::new(&robot.name, links, joints, source)?, warnings })
}

/// The line (from 1) of the `<joint name="NAME" …>` element in URDF text.
fn joint_line(text: &str, name: &str) -> Option<usize> {
    let mut from = 0;
    while let Some(i) = text[from..].find("<joint") {
        let start = from + i;
        let tag_end = text[start..].find('>').map_or(text.len(), |e| start + e);
        let tag = &text[start..tag_end];
        if tag.contains(&format!("name=\"{name}\"")) || tag.contains(&format!("name='{name}'")) {
            return Some(text[..start].matches('\n').count() + 1);
        }
        from = start + "<joint".len();
    }
    None
}

fn rgba(c: &[f64; 4]) -> [f32; 4] {
    [c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32]
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [roll, pitch, yaw] = p.rpy.0;
    // URDF's rpy is R = Rz(yaw)·Ry(pitch)·Rx(roll), which is nalgebra's Euler convention.
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(roll, pitch, yaw))
}

/// The colour of a visual that neither its description nor its mesh file colours.
pub const DEFAULT_RGBA: [f32; 4] = [0.7, 0.7, 0.7, 1.0];

/// The description's named materials: their colours and textures.
struct Named<'a> {
    colors: &'a HashMap<String, [f32; 4]>,
    textures: &'a HashMap<String, String>,
}

/// A visual's shapes: one, or one per part of a mesh file. The description's material colour
/// wins; a mesh part without one takes its file's (diffuse) colour. A texture (the
/// description's, else the file's) is drawn on a mesh with texture coordinates, multiplied by
/// the colour (white where none is given); one that cannot be drawn is a note, and the visual
/// is drawn in its colour.
fn visual(
    v: &urdf_rs::Visual,
    named: &Named,
    files: Files,
    options: &MeshOptions,
    budget: &mut Budget,
    notes: &mut Vec<WarningKind>,
) -> Result<Vec<Visual>, MeshProblem> {
    let material = v.material.as_ref();
    let described =
        material.and_then(|m| m.color.as_ref().map(|c| rgba(&c.rgba.0)).or_else(|| named.colors.get(&m.name).copied()));
    let texture_name = material
        .and_then(|m| m.texture.as_ref().map(|t| t.filename.clone()).or_else(|| named.textures.get(&m.name).cloned()))
        .filter(|t| !t.is_empty());
    let link_from_shape = pose(&v.origin);
    let simple = |geometry, notes: &mut Vec<WarningKind>| {
        if let Some(t) = &texture_name {
            let shape = match &geometry {
                Geometry::Box { .. } => "box",
                Geometry::Cylinder { .. } => "cylinder",
                _ => "sphere",
            };
            notes.push(WarningKind::TextureOnPrimitive { texture: t.clone(), shape });
        }
        vec![Visual { link_from_shape, geometry, rgba: described.unwrap_or(DEFAULT_RGBA) }]
    };
    Ok(match &v.geometry {
        urdf_rs::Geometry::Box { size } => simple(Geometry::Box { size: Vector3::from(size.0) }, notes),
        urdf_rs::Geometry::Cylinder { radius, length } | urdf_rs::Geometry::Capsule { radius, length } => {
            simple(Geometry::Cylinder { radius: *radius, length: *length }, notes)
        }
        urdf_rs::Geometry::Sphere { radius } => simple(Geometry::Sphere { radius: *radius }, notes),
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let scale = Vector3::from(scale.map_or([1.0; 3], |s| s.0));
            if !scale.iter().all(|s| *s != 0.0 && s.is_finite()) {
                return Err(MeshProblem::Bad(format!(
                    "mesh {filename} has scale {:?}: each factor must be a non-zero number",
                    scale.as_slice()
                )));
            }
            // A negative factor mirrors the mesh: drawn as its mirror image, scaled by the rest.
            let flip = [scale.x < 0.0, scale.y < 0.0, scale.z < 0.0];
            let scale = scale.abs();
            let described_texture = texture_name.as_ref().map(|t| meshes::load_texture(t, files, options));
            let mut out = Vec::new();
            for part in meshes::load(filename, files, options, budget)? {
                let texture = match (&described_texture, &part.texture) {
                    (Some(Ok(t)), _) if !part.mesh.uvs().is_empty() => Some(t.clone()),
                    (Some(Ok(_)), _) => {
                        notes.push(WarningKind::TextureWithoutCoordinates {
                            texture: texture_name.clone().unwrap_or_default(),
                            mesh: filename.clone(),
                        });
                        None
                    }
                    (Some(Err(e)), _) => {
                        notes.push(WarningKind::TextureUnreadable { mesh: filename.clone(), error: e.to_string() });
                        None
                    }
                    (None, Ok(t)) => t.clone(),
                    (None, Err(e)) => {
                        notes.push(WarningKind::TextureUndrawable { mesh: filename.clone(), error: e.to_string() });
                        None
                    }
                };
                let plain = if texture.is_some() { [1.0; 4] } else { DEFAULT_RGBA };
                let mesh = if flip.contains(&true) { meshes::mirrored(&part.mesh, flip) } else { part.mesh };
                out.push(Visual {
                    link_from_shape,
                    rgba: described.or(part.rgba).unwrap_or(plain),
                    geometry: Geometry::Mesh { mesh, scale, texture, filename: filename.clone() },
                });
            }
            out
        }
    })
}

fn joint(j: &urdf_rs::Joint, source: &str, acceleration: f64) -> Result<JointSpec, RobotError> {
    use urdf_rs::JointType as T;
    let unbounded =
        JointLimits { lower: f64::NEG_INFINITY, upper: f64::INFINITY, velocity: f64::INFINITY, acceleration };
    let bounded = JointLimits { lower: j.limit.lower, upper: j.limit.upper, velocity: j.limit.velocity, acceleration };
    let (kind, limits) = match j.joint_type {
        T::Fixed => (JointKind::Fixed, unbounded),
        T::Revolute => (JointKind::Revolute, bounded),
        T::Continuous => (JointKind::Revolute, JointLimits { velocity: bounded.velocity, ..unbounded }),
        T::Prismatic => (JointKind::Prismatic, bounded),
        ref other => {
            return Err(RobotError::UnsupportedJoint {
                path: source.to_string(),
                joint: j.name.clone(),
                kind: format!("{other:?}").to_lowercase(),
            })
        }
    };
    // A movable joint's limits bound every command: a velocity limit that is not a positive
    // number would let it move without bound, so it is refused, never read as "no limit".
    if kind != JointKind::Fixed && !(j.limit.velocity > 0.0 && j.limit.velocity.is_finite()) {
        return Err(RobotError::Structure {
            path: source.to_string(),
            message: format!(
                "joint '{}' has velocity limit {}: a movable joint needs a positive <limit velocity=\"…\"> in rad/s (m/s)",
                j.name, j.limit.velocity
            ),
        });
    }
    if kind != JointKind::Fixed
        && kind_has_position_limits(&j.joint_type)
        && !(j.limit.lower.is_finite() && j.limit.upper.is_finite())
    {
        return Err(RobotError::Structure {
            path: source.to_string(),
            message: format!(
                "joint '{}' has position limits {} to {}: both must be finite numbers",
                j.name, j.limit.lower, j.limit.upper
            ),
        });
    }
    if kind != JointKind::Fixed && limits.lower > limits.upper {
        return Err(RobotError::Structure {
            path: source.to_string(),
            message: format!("joint '{}' has lower limit {} above upper limit {}", j.name, limits.lower, limits.upper),
        });
    }
    let axis = Vector3::from(j.axis.xyz.0);
    let norm = axis.norm();
    if kind != JointKind::Fixed && !(norm > 1e-9) {
        return Err(RobotError::Structure {
            path: source.to_string(),
            message: format!("joint '{}' has a zero axis", j.name),
        });
    }
    Ok(JointSpec {
        name: j.name.clone(),
        kind,
        parent: j.parent.link.clone(),
        child: j.child.link.clone(),
        parent_from_joint: pose(&j.origin),
        axis: if norm > 0.0 { axis / norm } else { Vector3::z() },
        limits,
    })
}

/// The PRBT with its gripper and stereo rig, from the URDF built into the binary.
#[expect(clippy::expect_used, reason = "the built-in PRBT description is valid (tests parse it)")]
pub fn prbt() -> Chain {
    parse(super::PRBT_URDF, "built-in assets/prbt.urdf", super::PRBT_ACCELERATION_LIMIT)
        .expect("the built-in PRBT URDF is valid (tested)")
}

/// Whether a joint type's position limits bound it (a continuous joint turns freely).
fn kind_has_position_limits(t: &urdf_rs::JointType) -> bool {
    matches!(t, urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic)
}

/// The robot descriptions built into the binary, by the names `robot.urdf` gives them.
pub const BUILT_IN: [&str; 3] = ["builtin", "builtin:prbt", "builtin:ur_style"];

/// A built-in description by its name in [`BUILT_IN`] (None for any other name): "builtin" and
/// "builtin:prbt" are the PRBT, "builtin:ur_style" the UR-style arm drawn from meshes.
pub fn built_in(name: &str) -> Option<Result<Loaded, RobotError>> {
    match name {
        "builtin" | "builtin:prbt" => Some(Ok(Loaded { chain: prbt(), warnings: Vec::new() })),
        "builtin:ur_style" => Some(ur_style()),
        _ => None,
    }
}

/// The UR-style arm (assets/ur_style): a six-axis arm with UR5 kinematics, its links drawn from
/// STL, OBJ and COLLADA meshes built into the binary, with the PRBT's gripper and stereo rig.
pub fn ur_style() -> Result<Loaded, RobotError> {
    read(
        super::UR_STYLE_URDF,
        "built-in assets/ur_style/ur_style.urdf",
        super::PRBT_ACCELERATION_LIMIT,
        Files::BuiltIn(super::UR_STYLE_FILES),
        &MeshOptions::default(),
    )
}
