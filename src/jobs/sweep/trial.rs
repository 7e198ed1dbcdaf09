//! One trial's record: what a sweep keeps of a finished trial (a file in `trials/`), read back
//! bit-exact to resume, merge and report.

use serde::{Deserialize, Serialize};

use super::spec::Value;
use crate::record::summary::Summary;

/// One finished trial (a file in `trials/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub trial: usize,
    pub cell: usize,
    pub repeat: usize,
    /// The scenario's seed: `stereo-servo run BASE --seed S --set …` reruns the trial.
    pub seed: u64,
    /// One per parameter of the sweep, in its order.
    pub values: Vec<Value>,
    /// "ok", or "invalid: why" (the values make no valid scenario, or the run cannot start).
    pub status: String,
    pub controller: String,
    pub predictor: String,
    /// Grasp scenarios: grasped; tracking scenarios: converged; assembly: placed.
    pub success: bool,
    /// The run's summary.json (none for an invalid trial).
    pub summary: Option<Summary>,
    /// Wall-clock seconds of the trial (kept out of trials.csv: it differs from run to run).
    pub wall_time_s: f64,
}

impl TrialRecord {
    /// Equal as results: the wall-clock figures aside, which differ from run to run.
    pub(crate) fn same_result(&self, other: &TrialRecord) -> bool {
        let deterministic = |r: &TrialRecord| {
            let mut r = r.clone();
            r.wall_time_s = 0.0;
            if let Some(s) = r.summary.as_mut() {
                (s.wall_time_s, s.loop_rate_hz) = (0.0, 0.0);
            }
            r
        };
        deterministic(self) == deterministic(other)
    }
}
