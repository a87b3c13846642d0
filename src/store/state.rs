//! A run's state (`state.json`): how far it got, why it stopped, and which weights stand for it.

use serde::{Deserialize, Serialize};

use crate::model::TrainType;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunState {
    pub phase: PhaseKind,
    pub train_type: TrainType,
    pub envs: Vec<String>,
    pub step: u64,
    pub episodes: u64,
    pub finished: bool,
    /// Wall-clock seconds spent training (summed over resumes).
    pub train_s: f64,
    /// Moving-average return over the last `return_window` episodes at the end.
    pub final_return_ma: Option<f32>,
    /// Why training stopped (or that it has not yet).
    pub stop_reason: RunStop,
    /// The best probe so far, whose weights are in `best.safetensors` (runs that probe).
    #[serde(default)]
    pub best: Option<ProbeMark>,
    /// Seconds spent flying probes (on the probe's own thread, beside training: not a part
    /// of `train_s` the training waited for).
    #[serde(default)]
    pub probe_s: f64,
    /// The best `finetune.confirm_top` probes, best first; their weights wait in
    /// `candidate-<step>.safetensors` until the confirmation flight has chosen among them.
    #[serde(default)]
    pub candidates: Vec<ProbeMark>,
    /// The candidate the confirmation flight chose, whose weights are in `policy.safetensors`.
    #[serde(default)]
    pub chosen: Option<Confirmed>,
}

impl RunState {
    /// The state of a phase before its first step.
    pub fn start(phase: PhaseKind, train_type: TrainType, envs: &[String]) -> RunState {
        RunState {
            phase,
            train_type,
            envs: envs.to_vec(),
            step: 0,
            episodes: 0,
            finished: false,
            train_s: 0.0,
            final_return_ma: None,
            stop_reason: RunStop::Running,
            best: None,
            probe_s: 0.0,
            candidates: vec![],
            chosen: None,
        }
    }

    /// Which weights stand for the run: the confirmed candidate's, the best probe's (with the
    /// probes' share of the training time), or the last step's.
    pub fn policy_line(&self) -> String {
        match (self.chosen, self.best) {
            (Some(c), _) => format!(
                "confirmed: step {} of the best {} ({:.1} m; probe {:.1} m; probes {:.0} s)",
                c.step,
                self.candidates.len(),
                c.confirm_m,
                c.probe_m,
                self.probe_s
            ),
            (None, Some(b)) => format!(
                "best probe: step {} ({:.1} m; probes {:.0} s)",
                b.step, b.msf_m, self.probe_s
            ),
            (None, None) => "last step".into(),
        }
    }
}

/// One probe: the weights at `step` flew `msf_m` metres on average from the validation poses.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct ProbeMark {
    pub step: u64,
    pub msf_m: f32,
}

/// One candidate flown again: `probe_m` on the probe's poses, `confirm_m` on the others.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Confirmed {
    pub step: u64,
    pub probe_m: f32,
    pub confirm_m: f32,
}

/// Why a phase stopped, as `state.json` spells it.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum RunStop {
    /// Not stopped yet (runs written before this type kept an empty string).
    #[serde(alias = "")]
    Running,
    /// The phase's step budget.
    Budget,
    /// lastK reached e2e's threshold.
    Threshold,
    /// Ctrl-C.
    Interrupted,
}

impl std::fmt::Display for RunStop {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            RunStop::Running => "running",
            RunStop::Budget => "budget",
            RunStop::Threshold => "threshold",
            RunStop::Interrupted => "interrupted",
        })
    }
}

/// Which of the paper's two phases a run is.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum PhaseKind {
    /// The offline phase on the meta environments (`train-meta`).
    Meta,
    /// The online phase in one environment (`finetune`).
    Finetune,
}

impl std::fmt::Display for PhaseKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            PhaseKind::Meta => "meta",
            PhaseKind::Finetune => "finetune",
        })
    }
}
