//! The training phase's stop rules: Ctrl-C, and lastK's threshold.

use super::hooks::StopRule;
use super::RunLedger;
use crate::interrupt;
use crate::rl::{StepReport, Trainer};
use crate::store::{moving_average, RunState, RunStop};

/// Stops on Ctrl-C (with `stop` as the reason).
pub struct CtrlC<S> {
    pub stop: S,
}

impl<E, L, S: Clone> StopRule<E, L, S> for CtrlC<S> {
    fn before(&mut self, _: &Trainer, _: &E, _: &L) -> Option<S> {
        interrupt::requested().then(|| self.stop.clone())
    }
}

/// lastK's bar, set by the e2e run of the same environment and action space.
#[derive(Debug, Clone, Copy)]
pub struct Threshold {
    /// The moving-average return to reach (over the phase's `return_window` episodes).
    pub return_ma: f32,
    /// And, when set, the probe flight (m) the run's best probe must reach as well.
    pub probe_m: Option<f32>,
}

impl Threshold {
    pub(super) fn reached(&self, return_ma: f32, state: &RunState) -> bool {
        return_ma >= self.return_ma
            && self
                .probe_m
                .is_none_or(|p| state.best.is_some_and(|b| b.msf_m >= p))
    }
}

/// The threshold as a stop rule: checked when an episode ends, once a full window of
/// episodes is in.
#[derive(Debug, Clone, Copy)]
pub(super) struct ThresholdRule {
    pub threshold: Threshold,
    pub window: usize,
}

impl ThresholdRule {
    /// The moving-average return to judge after `report`'s step: `None` unless an episode
    /// has just ended and a full window of episodes is in.
    pub(super) fn judged_return(&self, l: &RunLedger, report: &StepReport) -> Option<f32> {
        let ma = moving_average(&l.returns, self.window)?;
        (l.returns.len() >= self.window && !report.episodes.is_empty()).then_some(ma)
    }

    /// Whether this step's judgement reads the best probe: the return part of the bar is met
    /// and the bar has a probe part. A probe still flying must land before it.
    pub(super) fn reads_probe(&self, l: &RunLedger, report: &StepReport) -> bool {
        self.threshold.probe_m.is_some()
            && self
                .judged_return(l, report)
                .is_some_and(|ma| ma >= self.threshold.return_ma)
    }
}

impl<E> StopRule<E, RunLedger, RunStop> for ThresholdRule {
    fn after(&mut self, _: &Trainer, _: &E, l: &RunLedger, report: &StepReport) -> Option<RunStop> {
        let ma = self.judged_return(l, report)?;
        self.threshold
            .reached(ma, &l.state)
            .then_some(RunStop::Threshold)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TrainType;
    use crate::store::{PhaseKind, ProbeMark};

    fn state(best: Option<f32>) -> RunState {
        RunState {
            best: best.map(|msf_m| ProbeMark { step: 0, msf_m }),
            ..RunState::start(PhaseKind::Finetune, TrainType::Last(4), &[])
        }
    }

    #[test]
    fn the_probe_threshold_needs_both_return_and_flight() {
        let ret = Threshold {
            return_ma: 2.0,
            probe_m: None,
        };
        assert!(ret.reached(2.0, &state(None)));
        assert!(!ret.reached(1.9, &state(Some(99.0))));
        let both = Threshold {
            probe_m: Some(10.0),
            ..ret
        };
        assert!(!both.reached(3.0, &state(None)));
        assert!(!both.reached(3.0, &state(Some(9.9))));
        assert!(!both.reached(1.0, &state(Some(11.0))));
        assert!(both.reached(3.0, &state(Some(10.0))));
    }
}
