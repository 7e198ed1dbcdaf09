//! The body that carries the cameras: the arm, or a free-flying rig, behind one type. It says
//! where the rig is, advances by a commanded twist (after the command latency, within the
//! arm's limits), and foresees where the next advance will put it with the same code, so that
//! the render-ahead frame and the step cannot drift apart.

use std::collections::VecDeque;

use nalgebra::{DVector, Isometry3, Matrix6xX, Vector3, Vector6};

use super::plan::Plan;
use super::world::push_arm;
use crate::render::Scene;
use crate::robot::Chain;
use crate::scenario::Scenario;
use crate::servo::{exp_twist, joints, FreeFlyer, JointConfig};

enum Kind {
    Arm { chain: Chain, rig_link: usize, flange_link: Option<usize>, q: Vec<f64>, dq: DVector<f64> },
    Free(FreeFlyer),
}

/// Where the body will be: its joints (none for a free rig) and its rig's pose.
#[derive(Debug, Clone)]
pub struct Posture {
    pub q: Vec<f64>,
    pub world_from_model_rig: Isometry3<f64>,
}

/// What one advance did, as log.csv records it (NaN where it does not apply).
#[derive(Debug, Clone, Copy)]
pub struct Moved {
    /// Joint positions at the start of the period and the rates held over it.
    pub q: [f64; 6],
    pub dq: [f64; 6],
    /// The flange at the start of the period (arms with a `prbt_flange` link).
    pub world_from_flange: Option<Isometry3<f64>>,
}

/// Where the body was at the start of the last control period, and how it moved over it (the
/// rates, or the twist, held over the period): its path between two steps, which an exposure
/// sees.
#[derive(Debug, Clone)]
enum Past {
    Arm { q: Vec<f64>, rates: DVector<f64> },
    Free { world_from_rig: Isometry3<f64>, twist: Vector6<f64> },
}

/// The arm or the free rig, with its command latency queue.
pub struct Body {
    kind: Kind,
    /// The last two periods' paths, the latest last (fewer before two advances: the body
    /// rested before its first). A frame's exposure and readout reach back two periods at most.
    past: VecDeque<Past>,
    /// Commands decided but not yet acting (`latency_frames` of them).
    pending: VecDeque<Vector6<f64>>,
    /// The rig's twist over the last control period (what the encoders report).
    executed: Vector6<f64>,
    dt: f64,
    joints: JointConfig,
}

impl Body {
    /// The body a plan starts from: the arm at its start configuration, or (with no chain) the
    /// free rig at its start pose; commands act `latency_frames` periods after they are decided.
    pub fn new(plan: &Plan, sc: &Scenario) -> Body {
        let kind = match &plan.chain {
            Some(chain) => Kind::Arm {
                chain: chain.clone(),
                rig_link: plan.rig_link,
                flange_link: plan.flange_link,
                q: plan.start_q.clone(),
                dq: DVector::zeros(chain.dof()),
            },
            None => Kind::Free(FreeFlyer::new(plan.world_from_rig0)),
        };
        Body {
            kind,
            past: VecDeque::new(),
            pending: (0..sc.latency_frames).map(|_| Vector6::zeros()).collect(),
            executed: Vector6::zeros(),
            dt: sc.dt,
            joints: sc.robot.joints,
        }
    }

    /// Whether the body has a gripper to grasp with (a free rig only looks).
    pub fn can_grasp(&self) -> bool {
        matches!(self.kind, Kind::Arm { .. })
    }

    pub fn world_from_model_rig(&self) -> Isometry3<f64> {
        match &self.kind {
            Kind::Arm { chain, rig_link, q, .. } => chain.forward_index(q, *rig_link),
            Kind::Free(flyer) => flyer.world_from_frame,
        }
    }

    /// Where the rig will be when a command decided now starts to act: the commands already
    /// on their way (the latency queue) applied to where it is, as rig twists.
    pub fn rig_at_effect(&self) -> Isometry3<f64> {
        self.pending.iter().fold(self.world_from_model_rig(), |pose, twist| pose * exp_twist(twist, self.dt))
    }

    /// How far the rig can turn about its optical axis, positive and negative (rad), before the
    /// joint that does such a turn (the last, when its axis lies within 37° of the optical
    /// axis) reaches its position limit less `robot.joints.position_margin`; None for a free rig
    /// or an arm whose last joint does not turn the cameras about their axis.
    pub fn turn_room(&self) -> Option<[f64; 2]> {
        let Kind::Arm { chain, rig_link, q, .. } = &self.kind else { return None };
        let last = chain.dof().checked_sub(1)?;
        let (root_from_rig, jac) = chain.jacobian_root_index(q, *rig_link);
        let axis = Vector3::new(jac[(3, last)], jac[(4, last)], jac[(5, last)]);
        // The joint's axis against the rig's optical axis (its z), both in the chain's root frame.
        let along = axis.dot(&(root_from_rig.rotation * Vector3::z()));
        if along.abs() < 0.8 {
            return None;
        }
        let limits = chain.movable_joints().last()?.limits;
        let margin = self.joints.position_margin;
        let (up, down) = ((limits.upper - margin - q[last]).max(0.0), (q[last] - limits.lower - margin).max(0.0));
        Some(if along > 0.0 { [up, down] } else { [down, up] })
    }

    /// The rig's twist over the last control period, after the arm's limits.
    pub fn executed(&self) -> Vector6<f64> {
        self.executed
    }

    /// Where the next [`Body::advance`] will put the body, known now when the command that will
    /// act next was decided earlier (a latency of a frame or more); None without latency.
    pub fn peek(&self) -> Option<Posture> {
        let applied = self.pending.front()?;
        Some(match &self.kind {
            Kind::Arm { chain, rig_link, q, dq, .. } => {
                let (_, rates) = joint_rates(chain, q, dq, applied, self.dt, &self.joints);
                let mut q = q.clone();
                integrate(&mut q, &rates, self.dt);
                let world_from_rig = chain.forward_index(&q, *rig_link);
                Posture { q, world_from_model_rig: world_from_rig }
            }
            Kind::Free(flyer) => {
                let mut flyer = *flyer;
                flyer.step(applied, self.dt);
                Posture { q: Vec::new(), world_from_model_rig: flyer.world_from_frame }
            }
        })
    }

    /// Queues `twist` (rig frame) behind the latency and moves by the one that acts now.
    pub fn advance(&mut self, twist: Vector6<f64>) -> Moved {
        self.pending.push_back(twist);
        let applied = self.pending.pop_front().unwrap_or_default();
        let mut moved = Moved { q: [f64::NAN; 6], dq: [f64::NAN; 6], world_from_flange: None };
        let (dt, limits) = (self.dt, self.joints);
        let past;
        match &mut self.kind {
            Kind::Arm { chain, flange_link, q, dq, .. } => {
                let (jac, rates) = joint_rates(chain, q, dq, &applied, dt, &limits);
                moved.q.copy_from_slice(&q[..6]);
                moved.dq.copy_from_slice(&rates.as_slice()[..6]);
                moved.world_from_flange = flange_link.map(|f| chain.forward_index(q, f));
                // What the rig actually does, as the encoders report it.
                let executed = &jac * &rates;
                self.executed = Vector6::from_iterator(executed.iter().copied());
                past = Some(Past::Arm { q: q.clone(), rates: rates.clone() });
                integrate(q, &rates, dt);
                *dq = rates;
            }
            Kind::Free(flyer) => {
                past = Some(Past::Free { world_from_rig: flyer.world_from_frame, twist: applied });
                flyer.step(&applied, dt);
                self.executed = applied;
            }
        }
        if let Some(p) = past {
            self.remember(p);
        }
        moved
    }

    /// Where the body was `back` seconds before now (0 ≤ back ≤ two control periods), on the
    /// paths of the last periods: the joints moving at the rates held over each (the free rig
    /// at its twist). Before the first advance the body rested where it started.
    pub fn posture_before(&self, back: f64) -> Posture {
        let back = back.clamp(0.0, 2.0 * self.dt);
        let (past, back) = match self.past.len() {
            0 => (None, 0.0),
            n if back <= self.dt => (self.past.get(n - 1), back),
            1 => (self.past.front(), self.dt),
            _ => (self.past.front(), back - self.dt),
        };
        match (&self.kind, past) {
            (Kind::Arm { chain, rig_link, .. }, Some(Past::Arm { q, rates })) => {
                let mut q = q.clone();
                integrate(&mut q, rates, self.dt - back);
                let world_from_model_rig = chain.forward_index(&q, *rig_link);
                Posture { q, world_from_model_rig }
            }
            (Kind::Free(_), Some(Past::Free { world_from_rig, twist })) => {
                Posture { q: Vec::new(), world_from_model_rig: world_from_rig * exp_twist(twist, self.dt - back) }
            }
            (Kind::Arm { q, .. }, _) => Posture { q: q.clone(), world_from_model_rig: self.world_from_model_rig() },
            (Kind::Free(flyer), _) => Posture { q: Vec::new(), world_from_model_rig: flyer.world_from_frame },
        }
    }

    fn remember(&mut self, past: Past) {
        if self.past.len() == 2 {
            self.past.pop_front();
        }
        self.past.push_back(past);
    }

    /// Appends the arm's shapes to a scene: at `posture` (a peeked one), or where it is now.
    pub fn draw(&self, scene: &mut Scene, posture: Option<&Posture>) {
        if let Kind::Arm { chain, q, .. } = &self.kind {
            let q = posture.map_or(q.as_slice(), |p| p.q.as_slice());
            push_arm(scene, chain, q, &Isometry3::identity());
        }
    }
}

/// The arm's joint rates over one control period commanded with `applied`, within its limits,
/// and the rig's Jacobian they were solved with.
fn joint_rates(
    chain: &Chain,
    q: &[f64],
    dq: &DVector<f64>,
    applied: &Vector6<f64>,
    dt: f64,
    j: &JointConfig,
) -> (Matrix6xX<f64>, DVector<f64>) {
    #[expect(clippy::expect_used, reason = "a plan is made only for a chain with a rig link")]
    let jac = chain.jacobian_local(q, "rig").expect("rig exists");
    let (dq_des, _) = joints::damped_inverse(&jac, applied, j);
    let (rates, _) = joints::limit(q, &dq_des, dq, &chain.limits(), dt, j);
    (jac, rates)
}

fn integrate(q: &mut [f64], rates: &DVector<f64>, dt: f64) {
    for (qi, d) in q.iter_mut().zip(rates.iter()) {
        *qi += d * dt;
    }
}
