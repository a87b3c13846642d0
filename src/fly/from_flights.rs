//! Off the drone: recorded flights replayed into the replay exactly as the flights filled it
//! (`navrl finetune --from-flights`: the paper's in-flight last2 fine-tuning, done afterwards
//! on a bigger computer), and the real-hallway Mean Safe Flight of their `flights.csv`
//! (`navrl eval-msf --flights`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use super::dataset::RecordedFlight;
use super::flights_csv::read_flights;
use super::policy::TelloPolicy;
use crate::config::Config;
use crate::durable;
use crate::eval::MsfResult;
use crate::model::{self, TrainType};
use crate::rl::Trainer;
use crate::store;
use crate::tfevents::{EventFile, Value};

/// Every step of `flights` (run directories of `navrl fly`, or their `dataset/`) stored in a
/// trainer over `policy`, in flight order, the operator's steps pinned; no training.
pub fn replay_flights(policy: TelloPolicy, flights: &[PathBuf]) -> Result<Trainer> {
    let Some(first) = flights.first() else {
        bail!("no flights given");
    };
    let mut env = RecordedFlight::open(first)?;
    let mut trainer = Trainer::new(policy.learner, &policy.rl, &env, policy.cfg.seed)
        .with_context(|| format!("{}: the flight does not fit the network", first.display()))?;
    for (k, dir) in flights.iter().enumerate() {
        if k > 0 {
            env = RecordedFlight::open(dir)?;
            // A new flight starts from its own first frame, as a new takeoff does.
            trainer.set_context(0, &env)?;
        }
        while let Some(rec) = env.next_step().cloned() {
            trainer.step_recorded(&mut env, &[rec.action], &[rec.expert])?;
        }
    }
    Ok(trainer)
}

pub struct FromFlightsArgs<'a> {
    /// Weights to start from (the ones flown, or the meta weights).
    pub checkpoint: &'a Path,
    pub flights: &'a [PathBuf],
    pub train_type: TrainType,
    /// Training iterations (PER mini-batches) over the recorded transitions.
    pub iterations: u64,
    pub out: &'a Path,
}

#[derive(Debug, Clone)]
pub struct FromFlightsSummary {
    pub transitions: usize,
    pub expert: usize,
    pub replay_digest: u64,
    pub first_loss: Option<f32>,
    pub last_loss: Option<f32>,
    pub weights: PathBuf,
}

/// Fine-tunes `a.checkpoint` on the recorded flights and writes `a.out/weights.safetensors`.
pub fn finetune_from_flights(cfg: &Config, a: &FromFlightsArgs) -> Result<FromFlightsSummary> {
    let policy = TelloPolicy::load(cfg, a.checkpoint, a.train_type)?;
    let (cfg, spec) = (policy.cfg.clone(), policy.spec.clone());
    let mut trainer = replay_flights(policy, a.flights)?;
    let batch = cfg.rl.batch;
    if trainer.replay.len() < batch {
        bail!(
            "the flights hold {} transitions, fewer than one batch of {batch} (fly with --train-type to record more, or lower rl.batch)",
            trainer.replay.len()
        );
    }
    let (transitions, expert, replay_digest) = (
        trainer.replay.len(),
        trainer.replay.pinned(),
        trainer.replay.digest(),
    );
    std::fs::create_dir_all(a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    durable::write_file(a.out.join("config.toml"), cfg.to_toml()?)?;
    let mut events = cfg
        .log
        .tensorboard
        .then(|| EventFile::open(a.out))
        .transpose()?;
    let (mut first_loss, mut last_loss) = (None, None);
    for i in 1..=a.iterations {
        let stats = trainer.train_once()?;
        let loss = stats.loss;
        first_loss.get_or_insert(loss);
        last_loss = Some(loss);
        if let Some(ev) = &mut events {
            let td = stats.td_abs.iter().sum::<f32>() / stats.td_abs.len().max(1) as f32;
            ev.add(i, "train/loss", Value::Scalar(loss))?;
            ev.add(i, "train/td_abs", Value::Scalar(td))?;
        }
        if i.is_multiple_of(cfg.rl.target_every.max(1)) {
            trainer.learner.sync_target()?;
        }
    }
    let weights = a.out.join("weights.safetensors");
    let h = store::header(&cfg, &spec, a.train_type, a.iterations);
    model::save(trainer.learner.model(), &h, &weights)?;
    if let Some(ev) = &events {
        ev.sync()?;
    }
    Ok(FromFlightsSummary {
        transitions,
        expert,
        replay_digest,
        first_loss,
        last_loss,
        weights,
    })
}

/// Real-hallway Mean Safe Flight: the safe flights of the crash-ended episodes of every
/// flight's `flights.csv` (the episode a landing cut short does not count), and how many
/// episodes were left out for that.
pub fn real_msf(flights: &[PathBuf]) -> Result<(MsfResult, usize)> {
    let mut crashed = vec![];
    let mut open = 0;
    for dir in flights {
        for line in read_flights(dir)? {
            if line.crashed {
                crashed.push(line.safe_flight_m);
            } else {
                open += 1;
            }
        }
    }
    if crashed.is_empty() {
        bail!("no crash-ended episode in these flights: Mean Safe Flight needs at least one");
    }
    let capped = vec![false; crashed.len()];
    Ok((MsfResult::from(crashed, capped), open))
}
