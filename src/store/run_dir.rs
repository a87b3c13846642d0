//! A run's directory: the resolved config, the weights, the run state (for `--resume`) and
//! metrics as JSON lines. Everything needed to regenerate its tables and plots.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::metrics::{read_lines, EpisodeLine, StepLine};
use super::state::{Confirmed, ProbeMark, RunState};
use crate::config::Config;
use crate::durable;
use crate::rl::EpisodeRecord;
use crate::tfevents::{event_files, EventFile};

pub const WEIGHTS: &str = "weights.safetensors";
/// The weights of the best probe (`finetune.probe_every`), the run's policy when present.
pub const BEST: &str = "best.safetensors";
/// The weights the confirmation flight chose among the best probes (`finetune.confirm_top`).
pub const POLICY: &str = "policy.safetensors";
const PROBES: &str = "probes.jsonl";
const CONFIRMS: &str = "confirm.jsonl";
const CANDIDATE: &str = "candidate-";
const STATE: &str = "state.json";
const CONFIG: &str = "config.toml";
const EPISODES: &str = "episodes.jsonl";
const STEPS: &str = "steps.jsonl";

/// The weights that stand for a run: the confirmed choice, else the best probe's when it
/// probed, else the last step's.
pub fn policy_weights(run: &Path) -> PathBuf {
    [POLICY, BEST]
        .iter()
        .map(|f| run.join(f))
        .find(|p| p.exists())
        .unwrap_or_else(|| run.join(WEIGHTS))
}

/// A run state from `state.json`'s text.
pub fn parse_state(text: &str) -> Result<RunState> {
    Ok(serde_json::from_str(text)?)
}

pub struct RunDir {
    pub path: PathBuf,
}

impl RunDir {
    /// A new run; an existing unfinished run is an error unless `resume` (then it continues).
    pub fn open(path: &Path, cfg: &Config, resume: bool) -> Result<(RunDir, Option<RunState>)> {
        let dir = RunDir {
            path: path.to_path_buf(),
        };
        let state = dir.state_if_any()?;
        match (&state, resume) {
            (Some(s), false) if !s.finished => {
                bail!("{} holds an unfinished run (step {}): pass --resume to continue it, or choose another --out", path.display(), s.step)
            }
            (Some(_), false) => bail!(
                "{} already holds a finished run; choose another --out or delete it",
                path.display()
            ),
            // A task killed between its first weights and its first state: nothing to go on.
            (None, true) if path.join(WEIGHTS).exists() && path.join(CONFIG).exists() => {
                tracing::warn!(
                    "{} has weights but no run state (stopped before its first checkpoint was complete): starting it over",
                    path.display()
                )
            }
            (None, true) if path.join(WEIGHTS).exists() => bail!(
                "{} has weights but no run state; cannot resume",
                path.display()
            ),
            _ => {}
        }
        std::fs::create_dir_all(path)
            .with_context(|| format!("cannot create run directory {}", path.display()))?;
        durable::remove_stale_parts(path)?;
        match &state {
            None => {
                for f in [WEIGHTS, STATE] {
                    let _ = std::fs::remove_file(path.join(f));
                }
                durable::write_file(path.join(CONFIG), cfg.to_toml()?.as_bytes())
                    .context("writing the resolved config")?;
                for f in [EPISODES, STEPS, PROBES, CONFIRMS, BEST, POLICY] {
                    let _ = std::fs::remove_file(path.join(f));
                }
                for f in event_files(path)? {
                    let _ = std::fs::remove_file(f);
                }
                dir.remove_candidates()?;
            }
            // Metrics logged after the last checkpoint describe steps the resumed run redoes.
            Some(s) => dir.truncate_metrics(s.step)?,
        }
        Ok((dir, state))
    }

    pub fn weights(&self) -> PathBuf {
        self.path.join(WEIGHTS)
    }

    pub fn best_weights(&self) -> PathBuf {
        self.path.join(BEST)
    }

    pub fn policy(&self) -> PathBuf {
        self.path.join(POLICY)
    }

    pub fn candidate_weights(&self, step: u64) -> PathBuf {
        self.path.join(format!("{CANDIDATE}{step}.safetensors"))
    }

    /// Deletes every candidate's weights (a new run, or a confirmed one).
    pub fn remove_candidates(&self) -> Result<()> {
        for e in std::fs::read_dir(&self.path)? {
            let e = e?;
            if e.file_name().to_string_lossy().starts_with(CANDIDATE) {
                std::fs::remove_file(e.path())
                    .with_context(|| format!("removing {}", e.path().display()))?;
            }
        }
        Ok(())
    }

    pub fn state(&self) -> Result<RunState> {
        let p = self.path.join(STATE);
        self.state_if_any()?
            .with_context(|| format!("no run state at {}", p.display()))
    }

    /// The run state, None when the run has none yet; a state that does not parse is an
    /// error (a run is never started over on top of one).
    pub fn state_if_any(&self) -> Result<Option<RunState>> {
        let p = self.path.join(STATE);
        let text = match std::fs::read_to_string(&p) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(e).with_context(|| format!("cannot read {}", p.display())),
        };
        parse_state(&text)
            .map(Some)
            .with_context(|| format!("corrupt run state {}", p.display()))
    }

    /// Written beside, synced and renamed, so a crash never leaves a half-written state; the
    /// metrics logged up to it are synced first, so a state on disk never runs ahead of them.
    pub fn save_state(&self, s: &RunState) -> Result<()> {
        for f in [EPISODES, STEPS, PROBES, CONFIRMS] {
            durable::sync_file(&self.path.join(f))?;
        }
        for f in event_files(&self.path)? {
            durable::sync_file(&f)?;
        }
        durable::write_file(
            self.path.join(STATE),
            serde_json::to_string_pretty(s)?.as_bytes(),
        )
        .context("saving the run state")
    }

    pub fn config(&self) -> Result<Config> {
        let p = self.path.join(CONFIG);
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("no config in run {}", self.path.display()))?;
        Config::from_toml(&text, &[]).with_context(|| format!("in {}", p.display()))
    }

    fn append(&self, file: &str, line: &impl Serialize) -> Result<()> {
        durable::append_line(&self.path.join(file), &serde_json::to_string(line)?, false)
    }

    pub fn log_episode(&self, e: &EpisodeRecord, env: &str) -> Result<()> {
        self.append(
            EPISODES,
            &EpisodeLine {
                episode: e.episode,
                step: e.step,
                ret: e.ret,
                distance_m: e.distance_m,
                steps: e.steps,
                env: env.to_string(),
            },
        )
    }

    pub fn log_step(&self, s: &StepLine) -> Result<()> {
        self.append(STEPS, s)
    }

    pub fn log_probe(&self, p: &ProbeMark) -> Result<()> {
        self.append(PROBES, p)
    }

    pub fn log_confirm(&self, c: &Confirmed) -> Result<()> {
        self.append(CONFIRMS, c)
    }

    pub fn confirms(&self) -> Result<Vec<Confirmed>> {
        read_lines(&self.path.join(CONFIRMS))
    }

    pub fn probes(&self) -> Result<Vec<ProbeMark>> {
        read_lines(&self.path.join(PROBES))
    }

    pub fn episodes(&self) -> Result<Vec<EpisodeLine>> {
        read_lines(&self.path.join(EPISODES))
    }

    /// The run's TensorBoard event file (`log.tensorboard`), appended from where it is.
    pub fn events(&self, cfg: &Config) -> Result<Option<EventFile>> {
        cfg.log
            .tensorboard
            .then(|| EventFile::open(&self.path))
            .transpose()
    }

    /// Drops metric lines and events past `step` (written beside and renamed).
    fn truncate_metrics(&self, step: u64) -> Result<()> {
        if !event_files(&self.path)?.is_empty() {
            EventFile::open(&self.path)?.keep_until(step)?;
        }
        #[derive(Deserialize)]
        struct At {
            step: u64,
        }
        for f in [EPISODES, STEPS, PROBES] {
            let p = self.path.join(f);
            let Ok(text) = std::fs::read_to_string(&p) else {
                continue;
            };
            let kept: String = durable::complete_lines(&text)
                .filter(|l| serde_json::from_str::<At>(l).is_ok_and(|a| a.step <= step))
                .map(|l| format!("{l}\n"))
                .collect();
            if kept.len() != text.len() {
                durable::write_file(&p, kept.as_bytes())
                    .with_context(|| format!("truncating {}", p.display()))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TrainType;
    use crate::store::{PhaseKind, RunStop};

    #[test]
    fn resuming_drops_metrics_logged_after_the_last_checkpoint() {
        let tmp = tempfile::tempdir().unwrap();
        let cfg = Config::load("tiny", &[]).unwrap();
        let (dir, _) = RunDir::open(tmp.path(), &cfg, false).unwrap();
        let line = |step| StepLine {
            step,
            loss: None,
            aux_loss: None,
            greedy: 0.5,
            steps_per_s: 1.0,
            return_ma: None,
        };
        for step in [100, 200, 300] {
            dir.log_step(&line(step)).unwrap();
        }
        dir.save_state(&RunState {
            step: 200,
            stop_reason: RunStop::Interrupted,
            ..RunState::start(PhaseKind::Meta, TrainType::E2e, &[])
        })
        .unwrap();
        // A crash after step 300 was logged but before its checkpoint: resume from 200.
        let (dir, state) = RunDir::open(tmp.path(), &cfg, true).unwrap();
        assert_eq!(state.map(|s| s.step), Some(200));
        let text = std::fs::read_to_string(dir.path.join(STEPS)).unwrap();
        let steps: Vec<u64> = text
            .lines()
            .map(|l| {
                serde_json::from_str::<serde_json::Value>(l).unwrap()["step"]
                    .as_u64()
                    .unwrap()
            })
            .collect();
        assert_eq!(steps, vec![100, 200]);
    }
}
