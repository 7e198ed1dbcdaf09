use std::sync::Arc;

use nalgebra::{Isometry3, Matrix6xX, Translation3, UnitQuaternion, Vector3};

use crate::mesh::{Texture, TriMesh};

use super::error::RobotError;

/// How a joint moves its child link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointKind {
    Fixed,
    /// Rotation about the joint's axis (continuous joints have infinite limits).
    Revolute,
    /// Translation along the joint's axis.
    Prismatic,
}

/// Position, velocity and acceleration limits of one movable joint (rad or m, per s, per s²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
    pub acceleration: f64,
}

/// A simple visual shape, in its link's frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    /// Full edge lengths along x, y, z.
    Box {
        size: Vector3<f64>,
    },
    /// Axis along z, centred on the origin.
    Cylinder {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// A triangle mesh (one part of a mesh file), scaled along its own axes, with the texture
    /// its coordinates index (the visual's colour then multiplies it).
    Mesh {
        mesh: Arc<TriMesh>,
        scale: Vector3<f64>,
        texture: Option<Arc<Texture>>,
        /// The file, as the description names it.
        filename: String,
    },
}

/// One visual element of a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Visual {
    pub link_from_shape: Isometry3<f64>,
    pub geometry: Geometry,
    pub rgba: [f32; 4],
}

/// A joint as described in a robot description: its parent and child links, its fixed origin and
/// its axis in the joint frame.
#[derive(Debug, Clone, PartialEq)]
pub struct JointSpec {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    pub parent_from_joint: Isometry3<f64>,
    pub axis: Vector3<f64>,
    pub limits: JointLimits,
}

/// A link with its visual shapes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinkSpec {
    pub name: String,
    pub visuals: Vec<Visual>,
}

#[derive(Debug, Clone)]
struct LinkNode {
    name: String,
    /// Joint indices from the root to this link, in order.
    path: Vec<usize>,
    visuals: Vec<Visual>,
}

/// A tree of links whose movable joints form a single serial chain; fixed links (a tool, a camera
/// mount, fingers) may branch anywhere. Joint values are ordered root to tip.
#[derive(Debug, Clone)]
pub struct Chain {
    name: String,
    joints: Vec<JointSpec>,
    links: Vec<LinkNode>,
    /// Indices into `joints` of the movable joints, root to tip.
    movable: Vec<usize>,
    /// For each joint, its position in `movable` (None for fixed joints).
    dof_index: Vec<Option<usize>>,
}

impl Chain {
    /// Builds a chain from links and joints, checking that they form a tree with a single root
    /// and that the movable joints lie on one path. `source` names the description in errors.
    pub fn new(name: &str, links: Vec<LinkSpec>, joints: Vec<JointSpec>, source: &str) -> Result<Self, RobotError> {
        let structure = |message: String| RobotError::Structure { path: source.to_string(), message };
        let index_of = |n: &str| links.iter().position(|l| l.name == n);
        let mut parent_joint: Vec<Option<usize>> = vec![None; links.len()];
        for (j, joint) in joints.iter().enumerate() {
            let Some(_) = index_of(&joint.parent) else {
                return Err(structure(format!(
                    "joint '{}' names parent link '{}', which is not defined",
                    joint.name, joint.parent
                )));
            };
            let Some(c) = index_of(&joint.child) else {
                return Err(structure(format!(
                    "joint '{}' names child link '{}', which is not defined",
                    joint.name, joint.child
                )));
            };
            if let Some(other) = parent_joint[c] {
                return Err(structure(format!(
                    "link '{}' is the child of both '{}' and '{}': the description has a loop",
                    joint.child, joints[other].name, joint.name
                )));
            }
            parent_joint[c] = Some(j);
        }
        let roots: Vec<usize> = (0..links.len()).filter(|&l| parent_joint[l].is_none()).collect();
        if roots.len() != 1 {
            let names: Vec<&str> = roots.iter().map(|&l| links[l].name.as_str()).collect();
            return Err(structure(if names.is_empty() {
                "no root link: every link has a parent, so the joints form a loop".to_string()
            } else {
                format!("expected one root link, found {}: {}", names.len(), names.join(", "))
            }));
        }
        // Paths from the root; a walk longer than the joint count means a cycle.
        let mut nodes = Vec::with_capacity(links.len());
        for (l, link) in links.iter().enumerate() {
            let mut path = Vec::new();
            let mut cur = l;
            while let Some(j) = parent_joint[cur] {
                path.push(j);
                if path.len() > joints.len() {
                    return Err(structure(format!("link '{}' lies on a loop of joints", link.name)));
                }
                #[expect(clippy::expect_used, reason = "every parent link was checked to exist above")]
                let parent = index_of(&joints[j].parent).expect("checked above");
                cur = parent;
            }
            path.reverse();
            nodes.push(LinkNode { name: link.name.clone(), path, visuals: link.visuals.clone() });
        }
        // The movable joints must all lie on the path to the deepest movable joint.
        let movable_all: Vec<usize> = (0..joints.len()).filter(|&j| joints[j].kind != JointKind::Fixed).collect();
        #[expect(clippy::unwrap_used, reason = "every joint child is a link checked to exist above")]
        let tip = movable_all.iter().copied().max_by_key(|&j| nodes[index_of(&joints[j].child).unwrap()].path.len());
        let mut movable = Vec::new();
        if let Some(tip) = tip {
            #[expect(clippy::unwrap_used, reason = "every joint child is a link checked to exist above")]
            let tip_path = &nodes[index_of(&joints[tip].child).unwrap()].path;
            movable = tip_path.iter().copied().filter(|&j| joints[j].kind != JointKind::Fixed).collect();
            if let Some(&off) = movable_all.iter().find(|j| !movable.contains(j)) {
                let branch_link = joints[off].parent.clone();
                return Err(RobotError::Branches {
                    path: source.to_string(),
                    link: branch_link,
                    joints: format!("'{}' is off the path to '{}'", joints[off].name, joints[tip].name),
                });
            }
        }
        let mut dof_index = vec![None; joints.len()];
        for (i, &j) in movable.iter().enumerate() {
            dof_index[j] = Some(i);
        }
        Ok(Chain { name: name.to_string(), joints, links: nodes, movable, dof_index })
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of movable joints.
    pub fn dof(&self) -> usize {
        self.movable.len()
    }

    /// The name of the root link.
    #[expect(clippy::expect_used, reason = "a chain is built only from a tree with one root")]
    pub fn root(&self) -> &str {
        &self.links.iter().find(|l| l.path.is_empty()).expect("one root").name
    }

    /// The movable joints, root to tip.
    pub fn movable_joints(&self) -> impl Iterator<Item = &JointSpec> {
        self.movable.iter().map(|&j| &self.joints[j])
    }

    pub fn limits(&self) -> Vec<JointLimits> {
        self.movable_joints().map(|j| j.limits).collect()
    }

    /// Sets the acceleration limit of every movable joint (URDF cannot express one).
    /// Turns `link` (the child of a fixed joint: a camera mount, a tool) about its own origin by
    /// `rotation`, in its own frame; everything fixed to it turns with it.
    pub fn rotate_fixed_link(
        &mut self,
        link: &str,
        rotation: &nalgebra::UnitQuaternion<f64>,
    ) -> Result<(), RobotError> {
        let joint = self
            .joints
            .iter_mut()
            .find(|j| j.child == link && j.kind == JointKind::Fixed)
            .ok_or_else(|| RobotError::UnknownLink(link.to_string()))?;
        joint.parent_from_joint.rotation *= rotation;
        Ok(())
    }

    pub fn set_acceleration_limit(&mut self, limit: f64) {
        for &j in &self.movable {
            self.joints[j].limits.acceleration = limit;
        }
    }

    /// Names of all links.
    pub fn link_names(&self) -> impl Iterator<Item = &str> {
        self.links.iter().map(|l| l.name.as_str())
    }

    /// Visual shapes of a link.
    pub fn visuals(&self, link: &str) -> Result<&[Visual], RobotError> {
        Ok(&self.links[self.link_index(link)?].visuals)
    }

    /// Index of a link, for repeated queries without name lookups.
    pub fn link_index(&self, link: &str) -> Result<usize, RobotError> {
        self.links.iter().position(|l| l.name == link).ok_or_else(|| RobotError::UnknownLink(link.to_string()))
    }

    /// Checks the length of q and that every joint lies within its position limits.
    pub fn check_within_limits(&self, q: &[f64]) -> Result<(), RobotError> {
        self.check_dof(q)?;
        for (joint, &qi) in self.movable_joints().zip(q) {
            let l = joint.limits;
            if !(qi >= l.lower && qi <= l.upper) {
                return Err(RobotError::OutOfLimit {
                    joint_name: joint.name.clone(),
                    position: qi,
                    min: l.lower,
                    max: l.upper,
                });
            }
        }
        Ok(())
    }

    pub(super) fn check_dof(&self, q: &[f64]) -> Result<(), RobotError> {
        if q.len() != self.dof() {
            return Err(RobotError::WrongDof { expected: self.dof(), got: q.len() });
        }
        Ok(())
    }

    fn joint_motion(&self, j: usize, q: &[f64]) -> Isometry3<f64> {
        let joint = &self.joints[j];
        match (joint.kind, self.dof_index[j]) {
            (JointKind::Revolute, Some(i)) => {
                Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_scaled_axis(joint.axis * q[i]))
            }
            (JointKind::Prismatic, Some(i)) => {
                Isometry3::from_parts(Translation3::from(joint.axis * q[i]), UnitQuaternion::identity())
            }
            _ => Isometry3::identity(),
        }
    }

    /// Pose of a link in the root frame: `root_from_link`.
    pub fn forward(&self, q: &[f64], link: &str) -> Result<Isometry3<f64>, RobotError> {
        self.check_dof(q)?;
        Ok(self.forward_index(q, self.link_index(link)?))
    }

    /// [`Chain::forward`] by link index; `q` must have [`Chain::dof`] entries.
    pub fn forward_index(&self, q: &[f64], link: usize) -> Isometry3<f64> {
        let mut root_from_link = Isometry3::identity();
        for &j in &self.links[link].path {
            root_from_link = root_from_link * self.joints[j].parent_from_joint * self.joint_motion(j, q);
        }
        root_from_link
    }

    /// The geometric Jacobian of a link in the root frame: rows (v; ω) are the linear velocity of
    /// the link's origin and its angular velocity, both expressed in the root frame.
    pub fn jacobian_root(&self, q: &[f64], link: &str) -> Result<Matrix6xX<f64>, RobotError> {
        self.check_dof(q)?;
        Ok(self.jacobian_root_index(q, self.link_index(link)?).1)
    }

    /// Returns (`root_from_link`, Jacobian in the root frame).
    pub fn jacobian_root_index(&self, q: &[f64], link: usize) -> (Isometry3<f64>, Matrix6xX<f64>) {
        let mut jac = Matrix6xX::zeros(self.dof());
        let mut root_from_frame = Isometry3::identity();
        // (dof index, axis in root, joint origin in root), gathered on the way to the link.
        let mut axes: Vec<(usize, JointKind, Vector3<f64>, Vector3<f64>)> = Vec::with_capacity(8);
        for &j in &self.links[link].path {
            let joint = &self.joints[j];
            let root_from_joint = root_from_frame * joint.parent_from_joint;
            if let Some(i) = self.dof_index[j] {
                let axis = root_from_joint.rotation * joint.axis;
                axes.push((i, joint.kind, axis, root_from_joint.translation.vector));
            }
            root_from_frame = root_from_joint * self.joint_motion(j, q);
        }
        let p = root_from_frame.translation.vector;
        for (i, kind, z, o) in axes {
            let (lin, ang) = match kind {
                JointKind::Revolute => (z.cross(&(p - o)), z),
                JointKind::Prismatic => (z, Vector3::zeros()),
                JointKind::Fixed => unreachable!("fixed joints have no dof index"),
            };
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(&ang);
        }
        (root_from_frame, jac)
    }

    /// The geometric Jacobian of a link in the link's own frame: it maps q̇ to the link's twist
    /// (v, ω) expressed in that link (the twist convention of the README's "Frames and conventions").
    pub fn jacobian_local(&self, q: &[f64], link: &str) -> Result<Matrix6xX<f64>, RobotError> {
        self.check_dof(q)?;
        let (root_from_link, jac) = self.jacobian_root_index(q, self.link_index(link)?);
        Ok(rotate_jacobian(&root_from_link.rotation.inverse(), &jac))
    }
}

/// Expresses both halves of a 6×n Jacobian in another frame: `frame_from_root * J`.
pub(crate) fn rotate_jacobian(frame_from_root: &UnitQuaternion<f64>, jac: &Matrix6xX<f64>) -> Matrix6xX<f64> {
    let r = frame_from_root.to_rotation_matrix();
    let mut out = Matrix6xX::zeros(jac.ncols());
    out.fixed_rows_mut::<3>(0).copy_from(&(r.matrix() * jac.fixed_rows::<3>(0)));
    out.fixed_rows_mut::<3>(3).copy_from(&(r.matrix() * jac.fixed_rows::<3>(3)));
    out
}
