//! What a run reports as it goes: the task's phase changes, the grasp and the placement as
//! judged, a face lost and found, and why vision missed what it missed. `summary.json` keeps
//! each as its time and its text (`Display`); code matches the variants.

use std::fmt;

/// A face a visual servo follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Face {
    /// The cube's top face.
    Target,
    /// The fixture's seat (an assembly's place servo).
    Fixture,
}

impl fmt::Display for Face {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(match self {
            Face::Target => "target",
            Face::Fixture => "fixture",
        })
    }
}

/// A camera of the pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Eye {
    Left,
    Right,
}

/// One event of a run.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// An image gave no corners of the face (`reason`: the detector's words).
    NoCorners { face: Face, eye: Eye, reason: String },
    /// Stereo matching dropped a corner's pair.
    CornerDropped { face: Face, corner: usize, reason: String },
    /// The servo's vision events reached their limit: later ones are not listed.
    VisionEventsCapped { face: Face },
    /// The face is lost: the arm stops.
    Lost { face: Face },
    /// The face is seen again: servoing resumes.
    Found { face: Face },
    /// The servo converged: the final approach along the tool axis begins.
    Converged,
    /// The world track of the cube when the gripper closes: its motion model and when the cube
    /// was last seen.
    CubeTrack { model: String, last_seen_s: f64 },
    /// The gripper closed within the tolerances.
    Grasped { position_error_mm: f64, orientation_error_deg: f64 },
    /// The gripper closed outside the tolerances.
    GraspMissed { position_error_mm: f64, orientation_error_deg: f64, tolerance_mm: f64, tolerance_deg: f64 },
    /// Why a grasp missed, where the features handed in explain it.
    MissedBecause { reason: String },
    /// The lift is over and the cube is carried to the fixture.
    LiftedToFixture,
    /// The lift is over: the task is done.
    Lifted,
    /// Over the fixture: the place servo on its seat begins.
    OverFixture,
    /// The arm did not reach the place location in time.
    TransferTimedOut { timeout_s: f64 },
    /// On the seat's features: the insertion along the tool axis begins.
    OnSeat,
    /// The gripper opened on the seat within the tolerances.
    Placed { position_error_mm: f64, orientation_error_deg: f64 },
    /// The gripper opened on the seat outside the tolerances.
    PlacementMissed { position_error_mm: f64, orientation_error_deg: f64, tolerance_mm: f64, tolerance_deg: f64 },
    /// The retreat is over: the assembly is done.
    Clear,
}

impl fmt::Display for Event {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        match self {
            Event::NoCorners { face, eye, reason } => {
                let eye = if *eye == Eye::Left { "left" } else { "right" };
                write!(f, "{face}: the {eye} image gave no corners: {reason}")
            }
            Event::CornerDropped { face, corner, reason } => {
                write!(f, "{face}: corner {corner} dropped by stereo matching: {reason}")
            }
            Event::VisionEventsCapped { face } => write!(f, "{face}: further vision failures are not listed"),
            Event::Lost { face } => write!(f, "{face} lost: the arm stops"),
            Event::Found { face } => write!(f, "{face} found again: servoing resumes"),
            Event::Converged => f.write_str("converged: final approach along the tool axis"),
            Event::CubeTrack { model, last_seen_s } => {
                write!(f, "cube track: {model}, last seen at {last_seen_s:.2} s")
            }
            Event::Grasped { position_error_mm: mm, orientation_error_deg: deg } => {
                write!(f, "grasped: {mm:.2} mm, {deg:.2}° from the grasp pose")
            }
            Event::GraspMissed { position_error_mm: mm, orientation_error_deg: deg, tolerance_mm, tolerance_deg } => {
                write!(f, "grasp missed: {mm:.2} mm, {deg:.2}° (tolerance {tolerance_mm} mm, {tolerance_deg}°)")
            }
            Event::MissedBecause { reason } => write!(f, "why the grasp missed: {reason}"),
            Event::LiftedToFixture => f.write_str("lifted: carrying the cube to the fixture"),
            Event::Lifted => f.write_str("lifted: done"),
            Event::OverFixture => f.write_str("over the fixture: servoing on its seat"),
            Event::TransferTimedOut { timeout_s } => {
                write!(f, "the arm did not reach the place location in {timeout_s} s: stopped")
            }
            Event::OnSeat => f.write_str("on the seat's features: putting the cube down along the tool axis"),
            Event::Placed { position_error_mm: mm, orientation_error_deg: deg } => {
                write!(f, "placed: {mm:.2} mm, {deg:.2}° from the seat")
            }
            Event::PlacementMissed {
                position_error_mm: mm,
                orientation_error_deg: deg,
                tolerance_mm,
                tolerance_deg,
            } => write!(
                f,
                "placement missed: {mm:.2} mm, {deg:.2}° from the seat (tolerance {tolerance_mm} mm, {tolerance_deg}°)"
            ),
            Event::Clear => f.write_str("clear of the fixture: done"),
        }
    }
}
