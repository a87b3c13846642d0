//! The phase loop and its hooks. Algorithm 1's loop is the same whether a simulator trains the
//! meta weights or a real drone fine-tunes its last layers in flight: stop rules, then what
//! drives the step (the world schedule, the operator), the step, what records it, what
//! evaluates the weights and what saves them. Each caller brings its hooks, and a ledger `L`:
//! the state its hooks share (a run's state and returns, a flight's tally).

use anyhow::Result;

use crate::env::Environment;
use crate::rl::{StepReport, Trainer};

/// What the driver decides before a step.
pub enum Next<S> {
    /// Step, with these operator actions per drone (`None`: the policy's; empty: all the policy's).
    Step(Vec<Option<usize>>),
    /// Nothing to step this round (the operator holds the drone); the recorder still runs.
    Wait,
    Stop(S),
}

/// Decides each round: the simulator's world schedule, a pilot's keys.
pub trait Driver<E, L, S> {
    fn next(&mut self, trainer: &mut Trainer, env: &mut E, ledger: &mut L) -> Result<Next<S>>;
}

/// Ends the loop: checked before every round and after every step.
pub trait StopRule<E, L, S> {
    fn before(&mut self, _trainer: &Trainer, _env: &E, _ledger: &L) -> Option<S> {
        None
    }
    fn after(
        &mut self,
        _trainer: &Trainer,
        _env: &E,
        _ledger: &L,
        _report: &StepReport,
    ) -> Option<S> {
        None
    }
}

/// One round as the recorder sees it.
pub struct Round<'a> {
    pub expert: &'a [Option<usize>],
    /// None for a round the driver waited out.
    pub report: Option<&'a StepReport>,
}

/// Keeps what happened: metrics and progress, a flight's dataset and status board.
pub trait Recorder<E, L> {
    fn record(
        &mut self,
        trainer: &Trainer,
        env: &E,
        ledger: &mut L,
        round: Round<'_>,
    ) -> Result<()>;
}

/// Judges the weights as training goes (model selection by probes).
pub trait Evaluator<L> {
    /// After a step, or with `finished` once the loop ended by its budget.
    fn evaluate(&mut self, trainer: &Trainer, ledger: &mut L, finished: bool) -> Result<()>;
    /// After a step is recorded and before the stop rules judge it: an evaluator whose
    /// judgement is still out (a probe flying beside training) takes it into the ledger
    /// here when a stop rule is about to read it.
    fn settle(&mut self, _trainer: &Trainer, _ledger: &mut L, _report: &StepReport) -> Result<()> {
        Ok(())
    }
}

/// Saves the weights every [`Checkpointer::every`] steps and at the end.
pub trait Checkpointer<L> {
    fn every(&self) -> u64;
    fn save(&mut self, trainer: &Trainer, ledger: &mut L, finished: bool) -> Result<()>;
}

/// One loop with its hooks; [`PhaseLoop::run`] returns the stop that ended it.
pub struct PhaseLoop<'h, E, L, S> {
    pub driver: &'h mut dyn Driver<E, L, S>,
    pub stops: Vec<&'h mut dyn StopRule<E, L, S>>,
    pub recorder: &'h mut dyn Recorder<E, L>,
    pub evaluator: Option<&'h mut dyn Evaluator<L>>,
    pub checkpointer: Option<&'h mut dyn Checkpointer<L>>,
}

impl<E: Environment, L, S> PhaseLoop<'_, E, L, S> {
    /// Runs to a stop; a training step still in the background is finished before the
    /// caller's final evaluation and save.
    pub fn run(&mut self, trainer: &mut Trainer, env: &mut E, ledger: &mut L) -> Result<S> {
        let stop = self.run_steps(trainer, env, ledger);
        let settled = trainer.settle();
        let stop = stop?;
        settled?;
        Ok(stop)
    }

    fn run_steps(&mut self, trainer: &mut Trainer, env: &mut E, ledger: &mut L) -> Result<S> {
        loop {
            for rule in self.stops.iter_mut() {
                if let Some(s) = rule.before(trainer, env, ledger) {
                    return Ok(s);
                }
            }
            let expert = match self.driver.next(trainer, env, ledger)? {
                Next::Stop(s) => return Ok(s),
                Next::Wait => {
                    let round = Round {
                        expert: &[],
                        report: None,
                    };
                    self.recorder.record(trainer, env, ledger, round)?;
                    continue;
                }
                Next::Step(expert) => expert,
            };
            let report = trainer.step_with(env, &expert)?;
            let round = Round {
                expert: &expert,
                report: Some(&report),
            };
            self.recorder.record(trainer, env, ledger, round)?;
            if let Some(e) = self.evaluator.as_deref_mut() {
                e.settle(trainer, ledger, &report)?;
            }
            for rule in self.stops.iter_mut() {
                if let Some(s) = rule.after(trainer, env, ledger, &report) {
                    return Ok(s);
                }
            }
            if let Some(e) = self.evaluator.as_deref_mut() {
                e.evaluate(trainer, ledger, false)?;
            }
            if let Some(c) = self.checkpointer.as_deref_mut() {
                if trainer.step.is_multiple_of(c.every().max(1)) {
                    c.save(trainer, ledger, false)?;
                }
            }
        }
    }
}

/// Stops once the trainer reaches `steps` (with `stop` as the reason).
pub struct StepBudget<S> {
    pub steps: u64,
    pub stop: S,
}

impl<E, L, S: Clone> StopRule<E, L, S> for StepBudget<S> {
    fn before(&mut self, trainer: &Trainer, _: &E, _: &L) -> Option<S> {
        (trainer.step >= self.steps).then(|| self.stop.clone())
    }
}
