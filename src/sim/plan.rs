//! The plan of a run: everything a scenario fixes before the first step, computed without a
//! renderer. The robot's chain and its links, the true cameras and the controller's model of
//! them, the start configuration, and each visual servo's target (the cube, and an assembly's
//! seat) with its goal image taught by showing.

use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};

use super::error::SimError;
use super::world::face_corners;
use crate::camera::{EpipolarBound, StereoRig};
use crate::robot::{urdf, Chain, RobotError};
use crate::scenario::{FixtureSection, Platform, Scenario, StartPivot, TaskKind};
use crate::servo::{Goal, POINTS};
use crate::vision::RowTolerance;

/// Pixels (ul, vl, ur, vr) of each of the four corners.
pub type CornerPixels = [[f64; 4]; POINTS];

/// What a visual servo aims at: the object whose top face it sees, and where the rig must be.
#[derive(Debug, Clone)]
pub struct ServoTarget {
    /// The quarter turn of the gripper about the object's vertical (the cube looks the same to
    /// the gripper every quarter turn; the plan takes the one that leaves the joints most room).
    pub turn: f64,
    /// Where the rig sits, in the object's frame, when the servo has converged.
    pub object_from_rig_goal: Isometry3<f64>,
    /// The goal image in pixels, as the true cameras see the object from there.
    pub goal_px: CornerPixels,
    /// The same goal read through the controller's camera model (normalized, with depths).
    pub goal: Goal,
}

/// An assembly's second servo target: the fixture's seat.
#[derive(Debug, Clone)]
pub struct SeatPlan {
    pub target: ServoTarget,
    /// The seat frame (where the placed cube's centre sits) in the fixture's frame.
    pub fixture_from_seat: Isometry3<f64>,
    /// The taught place location: the pre-place rig pose over where the fixture starts.
    pub world_from_rig_preplace: Isometry3<f64>,
    /// The fixture the seat is on, as the scenario describes it.
    pub fixture: FixtureSection,
}

/// Everything fixed for a run.
#[derive(Debug, Clone)]
pub struct Plan {
    /// The arm (None: a free-flying rig).
    pub chain: Option<Chain>,
    pub rig_link: usize,
    pub flange_link: Option<usize>,
    /// The tool centre point in the (modelled) rig frame.
    pub rig_from_tcp: Isometry3<f64>,
    /// The true cameras (they render the pixels and give the truth) and the controller's model.
    pub true_rig: StereoRig,
    pub model_rig: StereoRig,
    /// How far apart in rows stereo matching lets a pair lie: the detector's share
    /// (`vision.row_tolerance_px`) plus the calibration's epipolar error where the pair lies.
    pub row_tolerance: RowTolerance,
    /// Where the cameras really sit in the modelled `rig` frame (the hand–eye error).
    pub model_rig_from_true_rig: Isometry3<f64>,
    /// The start: the arm's configuration (six zeros for a free rig) and the rig's pose.
    pub start_q: Vec<f64>,
    pub world_from_rig0: Isometry3<f64>,
    pub cube: ServoTarget,
    pub seat: Option<SeatPlan>,
    /// What reading the robot description let pass (a mesh left out under
    /// `robot.allow_missing_meshes`), for the user to see.
    pub warnings: Vec<crate::robot::Warning>,
    /// The distractors on the table (`scene.clutter`).
    pub clutter: Vec<super::clutter::Distractor>,
    /// The table when it carries an image (`scene.table_image`): a textured mesh, made once.
    pub table_with_image: Option<crate::render::SceneObject>,
}

/// Where each corner of a face lies in the cameras: its depth in the rig frame and its exact
/// pixel in each camera (None behind it). `true_rig_from_object` places the object in the frame
/// of the true rig.
pub fn sight(
    rig: &StereoRig,
    true_rig_from_object: &Isometry3<f64>,
    corners: &[Point3<f64>; POINTS],
) -> [Sighting; POINTS] {
    corners.map(|c| {
        let p = true_rig_from_object * c;
        let px = [0, 1].map(|cam| rig.camera(cam).project(&(p - rig.camera_offset(cam))));
        Sighting { depth: p.z, px }
    })
}

/// One corner as the cameras see it.
#[derive(Debug, Clone, Copy)]
pub struct Sighting {
    pub depth: f64,
    /// Exact pixel in the left and the right camera; None behind the camera.
    pub px: [Option<Point2<f64>>; 2],
}

impl Sighting {
    /// The pixel in camera `cam` if it lies in the image, `margin` pixels inside its border.
    pub fn in_view(&self, rig: &StereoRig, cam: usize, margin: f64) -> Option<Point2<f64>> {
        self.px[cam].filter(|px| rig.camera(cam).contains(px, margin))
    }
}

/// A goal image taught by showing: the true cameras' view of the face's corners, read through
/// the controller's camera model. `what` names the face in errors.
fn teach(
    true_rig: &StereoRig,
    model_rig: &StereoRig,
    true_rig_from_object: &Isometry3<f64>,
    corners: &[Point3<f64>; POINTS],
    what: &str,
) -> Result<(CornerPixels, Goal), SimError> {
    let mut goal_px = [[f64::NAN; 4]; POINTS];
    let (mut left_px, mut right_px) = ([Point2::origin(); POINTS], [Point2::origin(); POINTS]);
    for (i, s) in sight(true_rig, true_rig_from_object, corners).iter().enumerate() {
        let (Some(l), Some(r)) = (s.px[0], s.px[1]) else {
            return Err(SimError::Invalid(format!("{what} is behind the cameras at its goal pose")));
        };
        goal_px[i] = [l.x, l.y, r.x, r.y];
        left_px[i] = l;
        right_px[i] = r;
    }
    let goal = goal_from_pixels(model_rig, &left_px, &right_px).ok_or_else(|| {
        SimError::Invalid(format!("the goal image of {what} cannot be read through the camera model"))
    })?;
    Ok((goal_px, goal))
}

impl Plan {
    /// Plans a run of `sc`: no renderer, no state.
    pub fn new(sc: &Scenario) -> Result<Plan, SimError> {
        let true_rig = StereoRig::new(sc.camera.intrinsics(), sc.camera.baseline_m)
            .map_err(|e| SimError::Invalid(e.to_string()))?;
        let model_rig = StereoRig::new(sc.controller_camera(), sc.controller_baseline())
            .map_err(|e| SimError::Invalid(e.to_string()))?;
        let mut warnings = Vec::new();
        let Mount { chain, rig_link, flange_link, rig_from_tcp } = Mount::of(sc, &mut warnings)?;
        // Pre-grasp: the tool centre point `standoff` above the cube's centre, tool z down, the
        // fingers across the side that leaves the joints furthest from their limits.
        let world_from_cube0 = sc.world_from_cube(0.0);
        let mut grasp_turn = 0.0;
        if let Some(c) = &chain {
            grasp_turn = roomiest_turn(c, &world_from_cube0, sc.task.standoff_m, &rig_from_tcp, &sc.robot.seed)
                .ok_or_else(|| {
                    SimError::GoalUnreachable(RobotError::Unreachable {
                        link: "rig".into(),
                        target: format!(
                            "the pre-grasp pose above the cube at ({:.3}, {:.3})",
                            sc.cube.position[0], sc.cube.position[1]
                        ),
                        why: "the inverse kinematics found none of the four quarter turns of the gripper about the cube from `robot.seed`".into(),
                        residual: f64::NAN,
                    })
                })?;
        }
        let cube_from_rig_goal = cube_from_tcp(sc.task.standoff_m, grasp_turn) * rig_from_tcp.inverse();
        // The cameras sit where the mount really puts them (a hand–eye error moves them off the
        // robot description's `rig` frame, which is all the controller knows).
        let model_rig_from_true_rig = sc.calibration.model_rig_from_true_rig();
        let corners = crate::sim::world::feature_corners(&sc.cube);
        let rig_from_cube_goal = model_rig_from_true_rig.inverse() * cube_from_rig_goal.inverse();
        let (goal_px, goal) = teach(&true_rig, &model_rig, &rig_from_cube_goal, &corners, "the cube")?;
        let cube = ServoTarget { turn: grasp_turn, object_from_rig_goal: cube_from_rig_goal, goal_px, goal };
        let clutter = match &sc.scene.clutter {
            Some(c) if c.count > 0 => super::clutter::place(sc, c, &true_rig, &cube_from_rig_goal)
                .map_err(|e| SimError::Invalid(format!("scene.clutter: {e}")))?,
            _ => Vec::new(),
        };
        let table_with_image = match &sc.scene.table_image {
            Some(path) => {
                let bad = |m: String| SimError::Invalid(format!("scene.table_image {path:?}: {m}"));
                let bytes = crate::files::read_bytes(std::path::Path::new(path), "a table image", 64 << 20)
                    .map_err(|e| bad(format!("cannot read it ({})", crate::io_message(&e))))?;
                let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes))
                    .with_guessed_format()
                    .map_err(|e| bad(format!("cannot read it ({e})")))?;
                let mut limits = image::Limits::default();
                limits.max_image_width = Some(8192);
                limits.max_image_height = Some(8192);
                reader.limits(limits);
                let img = reader
                    .decode()
                    .map_err(|e| bad(format!("cannot read it as PNG or JPEG, at most 8192 px a side ({e})")))?
                    .to_rgba8();
                let (w, h) = img.dimensions();
                let texture = crate::mesh::Texture::new(w, h, img.into_raw()).map_err(|e| bad(e.to_string()))?;
                let tile = sc.scene.texture_scale_m.unwrap_or(0.5);
                Some(super::world::table_with_image(
                    &super::world::Table::default(),
                    std::sync::Arc::new(texture),
                    tile,
                ))
            }
            None => None,
        };

        let pivot = cube_from_rig_goal.inverse() * Point3::origin();
        let (start_q, world_from_rig0) =
            start(sc, chain.as_ref(), rig_link, &(world_from_cube0 * cube_from_rig_goal), &pivot)?;
        // The grasp itself (the cube where it starts) must not take the arm through the table
        // either: the branch the start lies on reaches down to it.
        if let Some(c) = &chain {
            let world_from_rig_grasp = world_from_cube0 * cube_from_tcp(0.0, grasp_turn) * rig_from_tcp.inverse();
            if let Ok(q) = c.inverse_kinematics("rig", &world_from_rig_grasp, &start_q) {
                above_table(c, &q, "the grasp configuration")?;
            }
        }
        let start_view =
            sight(&true_rig, &((world_from_rig0 * model_rig_from_true_rig).inverse() * world_from_cube0), &corners);
        for (i, s) in start_view.iter().enumerate() {
            for (cam, name) in [(0, "left"), (1, "right")] {
                if s.in_view(&true_rig, cam, 2.0).is_none() {
                    return Err(SimError::NotInView { corner: i, camera: name });
                }
            }
        }
        let seat = match (&sc.fixture, sc.task.kind) {
            (Some(f), TaskKind::Assemble) => Some(plan_seat(
                sc,
                f,
                chain.as_ref(),
                &rig_from_tcp,
                &true_rig,
                &model_rig,
                &model_rig_from_true_rig,
                &world_from_rig0,
            )?),
            _ => None,
        };
        Ok(Plan {
            chain,
            rig_link,
            flange_link,
            rig_from_tcp,
            row_tolerance: RowTolerance {
                detection_px: sc.vision.row_tolerance_px,
                epipolar: match sc.calibration.epipolar_error_px {
                    Some(px) => EpipolarBound::constant(px),
                    None => EpipolarBound::between(&true_rig, &model_rig),
                },
            },
            true_rig,
            model_rig,
            model_rig_from_true_rig,
            start_q,
            world_from_rig0,
            cube,
            seat,
            warnings,
            clutter,
            table_with_image,
        })
    }
}

/// The arm (none for a free rig) and where its tool centre point sits.
struct Mount {
    chain: Option<Chain>,
    rig_link: usize,
    flange_link: Option<usize>,
    rig_from_tcp: Isometry3<f64>,
}

impl Mount {
    /// The arm of `sc` from its robot description and its mount, or a free rig's mount; what
    /// reading the description let pass goes to `warnings`.
    fn of(sc: &Scenario, warnings: &mut Vec<crate::robot::Warning>) -> Result<Mount, SimError> {
        // A camera tilt turns the rig toward the tool about its x axis (the optical axis leans
        // toward +y, where the tool centre point sits).
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -sc.robot.camera_tilt_deg.to_radians());
        let chain = match sc.robot.platform {
            Platform::Free => None,
            Platform::Arm => Some(description(sc, &tilt, warnings)?),
        };
        let (rig_link, flange_link, rig_from_tcp) = match &chain {
            Some(c) => {
                if c.dof() != 6 {
                    return Err(SimError::Invalid(format!("the arm has {} joints; the simulator logs six", c.dof())));
                }
                let flange = ["prbt_flange", "flange", "tool0"].iter().find_map(|n| c.link_index(n).ok());
                (link(c, "rig")?, flange, rig_from_tcp_of(c)?)
            }
            // A free rig carries the mount it is given, or its description's: the built-in one
            // puts the tool centre point 0.055 m along +y and 0.06 m along +z.
            None => {
                let untilted = Isometry3::from_parts(Default::default(), tilt.inverse());
                let rig_from_tcp = match (sc.robot.tcp_offset_m, sc.robot.urdf.as_str()) {
                    (Some([x, y, z]), _) => untilted * Isometry3::translation(x, y, z),
                    (None, "builtin" | "builtin:prbt") => untilted * Isometry3::translation(0.0, 0.055, 0.06),
                    (None, _) => rig_from_tcp_of(&description(sc, &tilt, warnings)?)?,
                };
                (0, None, rig_from_tcp)
            }
        };
        Ok(Mount { chain, rig_link, flange_link, rig_from_tcp })
    }
}

/// The robot description of `sc` as a chain, its rig turned by the camera tilt.
fn description(
    sc: &Scenario,
    tilt: &UnitQuaternion<f64>,
    warnings: &mut Vec<crate::robot::Warning>,
) -> Result<Chain, SimError> {
    let options = crate::robot::MeshOptions {
        package_paths: sc.robot.package_paths.iter().map(std::path::PathBuf::from).collect(),
        allow_missing: sc.robot.allow_missing_meshes,
        ..Default::default()
    };
    let loaded = match urdf::built_in(&sc.robot.urdf) {
        Some(built_in) => {
            let mut l = built_in?;
            l.chain.set_acceleration_limit(sc.robot.acceleration_limit);
            l
        }
        None => urdf::load(std::path::Path::new(&sc.robot.urdf), sc.robot.acceleration_limit, &options)?,
    };
    warnings.extend(loaded.warnings);
    let mut c = loaded.chain;
    if sc.robot.camera_tilt_deg != 0.0 {
        c.rotate_fixed_link("rig", tilt)
            .map_err(|_| SimError::Invalid("robot.camera_tilt_deg needs a `rig` link on a fixed joint".into()))?;
    }
    Ok(c)
}

fn link(c: &Chain, n: &str) -> Result<usize, SimError> {
    c.link_index(n).map_err(|_| SimError::MissingLink(n.to_string()))
}

/// The tool centre point of a robot description's mount, in its rig frame.
fn rig_from_tcp_of(c: &Chain) -> Result<Isometry3<f64>, SimError> {
    let (r, t) = (link(c, "rig")?, link(c, "tcp")?);
    let q0 = vec![0.0; c.dof()];
    Ok(c.forward_index(&q0, r).inverse() * c.forward_index(&q0, t))
}

/// An assembly's seat: the quarter turn over it with the most joint room, its goal image taught
/// at the pre-place pose, the taught place location; refused when the fixture is in view at
/// the start (two marked faces would leave the vision stage to guess which one to servo on).
// The pieces of the plan being made (it does not exist yet): one argument each.
#[allow(clippy::too_many_arguments)]
fn plan_seat(
    sc: &Scenario,
    f: &FixtureSection,
    chain: Option<&Chain>,
    rig_from_tcp: &Isometry3<f64>,
    true_rig: &StereoRig,
    model_rig: &StereoRig,
    model_rig_from_true_rig: &Isometry3<f64>,
    world_from_rig0: &Isometry3<f64>,
) -> Result<SeatPlan, SimError> {
    let world_from_fixture0 = f.world_from_fixture(0.0);
    let fixture_from_seat = Isometry3::translation(0.0, 0.0, (f.size_m + sc.cube.size_m) / 2.0);
    let seat0 = world_from_fixture0 * fixture_from_seat;
    let turn = match chain {
        Some(c) => roomiest_turn(c, &seat0, f.standoff_m, rig_from_tcp, &sc.robot.seed)
            .ok_or(SimError::PlaceUnreachable(f.position[0], f.position[1]))?,
        None => 0.0,
    };
    let seat_from_rig_goal = cube_from_tcp(f.standoff_m, turn) * rig_from_tcp.inverse();
    let true_rig_from_fixture = (seat_from_rig_goal * model_rig_from_true_rig).inverse() * fixture_from_seat.inverse();
    let seat_corners = face_corners(f.size_m);
    let (goal_px, goal) = teach(true_rig, model_rig, &true_rig_from_fixture, &seat_corners, "the seat")?;
    // At the start only the cube may be in view: two marked faces would leave the
    // vision stage to guess which one to servo on.
    let fixture_view =
        sight(true_rig, &((world_from_rig0 * model_rig_from_true_rig).inverse() * world_from_fixture0), &seat_corners);
    if fixture_view.iter().any(|s| (0..2).any(|cam| s.in_view(true_rig, cam, -20.0).is_some())) {
        return Err(SimError::Invalid(
            "the fixture is in view at the start, beside the cube: move it (fixture.position) out of the cameras' view"
                .into(),
        ));
    }
    Ok(SeatPlan {
        target: ServoTarget { turn, object_from_rig_goal: seat_from_rig_goal, goal_px, goal },
        fixture_from_seat,
        world_from_rig_preplace: seat0 * seat_from_rig_goal,
        fixture: f.clone(),
    })
}

/// The start configuration and rig pose: `task.start_offset` and `task.start_rotation_deg`
/// relative to the pre-grasp rig pose (solved on the pre-grasp pose's branch of the arm), or
/// `robot.start_q`. The rotation turns about the offset rig's origin, or, with
/// `task.start_pivot = "target"`, about `pivot` (the target's centre in the pre-grasp rig frame)
/// carried along by the offset.
#[expect(clippy::expect_used, reason = "the loop tries at least one start seed, and each failure sets first_error")]
fn start(
    sc: &Scenario,
    chain: Option<&Chain>,
    rig_link: usize,
    world_from_rig_pregrasp: &Isometry3<f64>,
    pivot: &Point3<f64>,
) -> Result<(Vec<f64>, Isometry3<f64>), SimError> {
    let r = sc.task.start_rotation_deg.map(f64::to_radians);
    let turn = UnitQuaternion::from_euler_angles(r[0], r[1], r[2]);
    let about = match sc.task.start_pivot {
        StartPivot::Rig => Isometry3::from_parts(Translation3::identity(), turn),
        StartPivot::Target => {
            Translation3::from(pivot.coords)
                * Isometry3::from_parts(Translation3::identity(), turn)
                * Translation3::from(-pivot.coords)
        }
    };
    let goal_rig_from_start = Translation3::from(Vector3::from(sc.task.start_offset)) * about;
    let mut world_from_rig0 = world_from_rig_pregrasp * goal_rig_from_start;
    let Some(c) = chain else {
        return Ok((vec![0.0; 6], world_from_rig0));
    };
    // The pre-grasp pose must be reachable too, or the task is impossible; the start is solved
    // from it, so that both lie on the same branch of the arm.
    let pre =
        c.inverse_kinematics("rig", world_from_rig_pregrasp, &sc.robot.seed).map_err(SimError::GoalUnreachable)?;
    above_table(c, &pre, "the pre-grasp configuration")?;
    if let Some(q) = sc.robot.start_q {
        c.check_within_limits(&q).map_err(SimError::StartUnreachable)?;
        above_table(c, &q, "robot.start_q")?;
        world_from_rig0 = c.forward_index(&q, rig_link);
        return Ok((q.to_vec(), world_from_rig0));
    }
    // A start turned far about the tool axis may need the last joint on its other side, or the
    // wrist flipped (q4 + π, −q5, q6 + π: the same flange pose).
    let pi = std::f64::consts::PI;
    let seeds = [(0.0, 1.0, 0.0), (0.0, 1.0, pi), (0.0, 1.0, -pi), (pi, -1.0, pi), (-pi, -1.0, -pi)];
    let (mut first_error, mut through_table) = (None, None);
    for (d4, s5, d6) in seeds {
        let mut seed = pre.clone();
        let n = c.dof();
        if n >= 3 {
            seed[n - 3] += d4;
            seed[n - 2] *= s5;
            seed[n - 1] += d6;
        }
        match c.inverse_kinematics("rig", &world_from_rig0, &seed) {
            // A solution through the table is no start: the next seed may find one above it.
            Ok(q) => match above_table(c, &q, "the start configuration") {
                Ok(()) => return Ok((q, world_from_rig0)),
                Err(e) => {
                    through_table.get_or_insert(e);
                }
            },
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    Err(through_table.unwrap_or_else(|| SimError::StartUnreachable(first_error.expect("tried"))))
}

/// Refuses a configuration that puts a link's origin (a joint) below the table's top: an arm
/// through the table is a branch of the inverse kinematics no real arm can take.
fn above_table(chain: &Chain, q: &[f64], what: &str) -> Result<(), SimError> {
    let table = super::world::Table::default();
    let top = table.centre.z + table.size.z / 2.0;
    for (index, name) in chain.link_names().enumerate() {
        let z = chain.forward_index(q, index).translation.z;
        if z < top - 1e-3 {
            return Err(SimError::Invalid(format!(
                "{what} puts link '{name}' {:.3} m below the table's top (joints {}): choose a robot.seed \
                 on the arm's branch above the table (or a robot.start_q)",
                top - z,
                q.iter().map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(", ")
            )));
        }
    }
    Ok(())
}

/// Of the four quarter turns of the gripper over an object (the cube looks the same to it every
/// quarter turn), the one whose pose `standoff` above the object leaves the joints furthest from
/// their limits; None when none is reachable.
fn roomiest_turn(
    chain: &Chain,
    world_from_object: &Isometry3<f64>,
    standoff: f64,
    rig_from_tcp: &Isometry3<f64>,
    seed: &[f64],
) -> Option<f64> {
    let limits = chain.limits();
    let mut best = (f64::INFINITY, None);
    for k in 0..4 {
        let turn = k as f64 * std::f64::consts::FRAC_PI_2;
        let pre = world_from_object * cube_from_tcp(standoff, turn) * rig_from_tcp.inverse();
        if let Ok(q) = chain.inverse_kinematics("rig", &pre, seed) {
            let worst = q.iter().zip(&limits).map(|(q, l)| (q / l.upper.max(-l.lower)).abs()).fold(0.0, f64::max);
            if worst < best.0 {
                best = (worst, Some(turn));
            }
        }
    }
    best.1
}

/// The grasp frame in the cube: the tool centre point `standoff` above the cube's centre, its z
/// axis pointing down into the cube, turned by `turn` about the cube's z axis.
pub fn cube_from_tcp(standoff: f64, turn: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, standoff),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), turn)
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

/// The controller's goal from taught pixels: normalized through the model, depth from disparity.
fn goal_from_pixels(rig: &StereoRig, left: &[Point2<f64>; POINTS], right: &[Point2<f64>; POINTS]) -> Option<Goal> {
    let mut goal = Goal { left: [Vector2::zeros(); POINTS], right: [Vector2::zeros(); POINTS], depth: [0.0; POINTS] };
    for i in 0..POINTS {
        goal.left[i] = rig.left.normalized_from_pixel(left[i])?;
        goal.right[i] = rig.right.normalized_from_pixel(right[i])?;
        goal.depth[i] = rig.triangulate(left[i], right[i]).ok()?.point_in_rig.z;
    }
    Some(goal)
}
