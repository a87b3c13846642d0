//! The phase loop's order, with hooks that write down what they see: stop rules before every
//! round and after every step, the driver's operator actions reaching the environment, wait
//! rounds recorded but not stepped, evaluations after each step, checkpoints on their cadence.

use anyhow::Result;
use navrl::config::Config;
use navrl::env::{Environment, Step};
use navrl::model::{self, AlexNetDuel, TrainType};
use navrl::phase::{
    Checkpointer, Driver, Evaluator, Next, PhaseLoop, Recorder, Round, StepBudget, StopRule,
};
use navrl::rl::{Learner, StepReport, Trainer};

/// A grey frame; every episode ends after three steps; it keeps the actions it was given.
struct Steps3 {
    frame: Vec<u8>,
    t: usize,
    actions: Vec<usize>,
}

impl Environment for Steps3 {
    fn num_envs(&self) -> usize {
        1
    }
    fn num_actions(&self) -> usize {
        3
    }
    fn frame_size(&self) -> (u32, u32) {
        (36, 36)
    }
    fn observation(&self, _: usize) -> &[u8] {
        &self.frame
    }
    fn step(&mut self, actions: &[usize]) -> Result<Vec<Step>> {
        self.actions.push(actions[0]);
        self.t += 1;
        let done = self.t.is_multiple_of(3);
        Ok(vec![Step {
            reward: 0.0,
            done,
            crash: None,
            distance_m: 0.1,
            episode_m: 0.1,
        }])
    }
}

/// What the hooks saw, in order.
#[derive(Default)]
struct Log(Vec<String>);

/// Waits on odd rounds, flies action 2 for the operator on even ones.
struct Operator {
    round: usize,
}

impl Driver<Steps3, Log, &'static str> for Operator {
    fn next(&mut self, t: &mut Trainer, _: &mut Steps3, l: &mut Log) -> Result<Next<&'static str>> {
        self.round += 1;
        l.0.push(format!("drive {}", t.step));
        Ok(match self.round % 2 {
            1 => Next::Wait,
            _ => Next::Step(vec![Some(2)]),
        })
    }
}

/// Stops after the step that ends the second episode.
struct SecondEpisode;

impl StopRule<Steps3, Log, &'static str> for SecondEpisode {
    fn after(&mut self, t: &Trainer, _: &Steps3, _: &Log, r: &StepReport) -> Option<&'static str> {
        (!r.episodes.is_empty() && t.episodes >= 2).then_some("episodes")
    }
}

struct Hooks;

impl Recorder<Steps3, Log> for Hooks {
    fn record(&mut self, t: &Trainer, _: &Steps3, l: &mut Log, r: Round<'_>) -> Result<()> {
        l.0.push(match r.report {
            Some(_) => format!("record {} {:?}", t.step, r.expert),
            None => format!("wait {}", t.step),
        });
        Ok(())
    }
}

impl Evaluator<Log> for Hooks {
    fn evaluate(&mut self, t: &Trainer, l: &mut Log, finished: bool) -> Result<()> {
        l.0.push(format!("evaluate {} {finished}", t.step));
        Ok(())
    }
    fn settle(&mut self, t: &Trainer, l: &mut Log, _: &StepReport) -> Result<()> {
        l.0.push(format!("settle {}", t.step));
        Ok(())
    }
}

impl Checkpointer<Log> for Hooks {
    fn every(&self) -> u64 {
        2
    }
    fn save(&mut self, t: &Trainer, l: &mut Log, finished: bool) -> Result<()> {
        l.0.push(format!("save {} {finished}", t.step));
        Ok(())
    }
}

fn trainer(env: &Steps3) -> Trainer {
    let cfg = Config::load("tiny", &["actions.kind=tello".into()]).unwrap();
    let spec = cfg.net_spec().unwrap();
    let dev = model::device_for(cfg.model.backend).unwrap();
    let net = AlexNetDuel::init(&spec, 1, &dev);
    let learner = Learner::new(net, spec, TrainType::E2e, &cfg.rl, &dev).unwrap();
    let mut t = Trainer::new(learner, &cfg.rl, env, 1).unwrap();
    t.learn = false;
    t
}

fn env() -> Steps3 {
    Steps3 {
        frame: vec![128; 3 * 36 * 36],
        t: 0,
        actions: vec![],
    }
}

#[test]
fn the_loop_runs_its_hooks_in_order_and_stops_on_the_first_rule() {
    let mut env = env();
    let mut t = trainer(&env);
    let (mut op, mut rec, mut eval, mut save) = (Operator { round: 0 }, Hooks, Hooks, Hooks);
    let mut second = SecondEpisode;
    let mut budget = StepBudget {
        steps: 100,
        stop: "budget",
    };
    let mut log = Log::default();
    let stop = PhaseLoop {
        driver: &mut op,
        stops: vec![&mut budget, &mut second],
        recorder: &mut rec,
        evaluator: Some(&mut eval),
        checkpointer: Some(&mut save),
    }
    .run(&mut t, &mut env, &mut log)
    .unwrap();
    assert_eq!(stop, "episodes");
    assert_eq!(t.step, 6, "two episodes of three steps");
    assert_eq!(
        env.actions,
        vec![2; 6],
        "the operator's action reached the drone"
    );
    let first_two_steps: Vec<&str> = log.0.iter().take(11).map(|s| s.as_str()).collect();
    assert_eq!(
        first_two_steps,
        [
            "drive 0",
            "wait 0",
            "drive 0",
            "record 1 [Some(2)]",
            "settle 1",
            "evaluate 1 false",
            "drive 1",
            "wait 1",
            "drive 1",
            "record 2 [Some(2)]",
            "settle 2",
        ]
    );
    let saves: Vec<&String> = log.0.iter().filter(|s| s.starts_with("save")).collect();
    assert_eq!(
        saves,
        ["save 2 false", "save 4 false"],
        "every 2 steps; step 6 stopped first"
    );
    // The evaluator settles before the stop rules judge the step that ends the loop.
    assert_eq!(log.0.last().map(|s| s.as_str()), Some("settle 6"));
}

#[test]
fn a_budget_stops_before_the_round_that_would_pass_it() {
    let mut env = env();
    let mut t = trainer(&env);
    let (mut op, mut rec) = (Operator { round: 0 }, Hooks);
    let mut budget = StepBudget {
        steps: 3,
        stop: "budget",
    };
    let mut log = Log::default();
    let stop = PhaseLoop {
        driver: &mut op,
        stops: vec![&mut budget],
        recorder: &mut rec,
        evaluator: None,
        checkpointer: None,
    }
    .run(&mut t, &mut env, &mut log)
    .unwrap();
    assert_eq!((stop, t.step), ("budget", 3));
    assert!(!log.0.iter().any(|s| s == "drive 3"), "{:?}", log.0);
}
