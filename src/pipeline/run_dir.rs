//! A run's directory: the resolved config, the weights, the run state (for `--resume`) and
//! metrics as JSON lines. Everything needed to regenerate its tables and plots.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::model::TrainType;
use crate::rl::EpisodeRecord;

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

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct RunState {
    /// "meta" or "finetune".
    pub phase: String,
    pub train_type: TrainType,
    pub envs: Vec<String>,
    pub step: u64,
    pub episodes: u64,
    pub finished: bool,
    /// Wall-clock seconds spent training (summed over resumes).
    pub train_s: f64,
    /// Moving-average return over the last `return_window` episodes at the end.
    pub final_return_ma: Option<f32>,
    /// Why training stopped: "budget", "threshold", "interrupted".
    pub stop_reason: String,
    /// The best probe so far, whose weights are in `best.safetensors` (runs that probe).
    #[serde(default)]
    pub best: Option<ProbeMark>,
    /// Seconds of `train_s` spent flying probes.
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
    pub fn start(phase: &str, train_type: TrainType, envs: &[String]) -> RunState {
        RunState {
            phase: phase.to_string(),
            train_type,
            envs: envs.to_vec(),
            step: 0,
            episodes: 0,
            finished: false,
            train_s: 0.0,
            final_return_ma: None,
            stop_reason: String::new(),
            best: None,
            probe_s: 0.0,
            candidates: vec![],
            chosen: None,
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

/// The weights that stand for a run: the confirmed choice, else the best probe's when it
/// probed, else the last step's.
pub fn policy_weights(run: &Path) -> PathBuf {
    [POLICY, BEST]
        .iter()
        .map(|f| run.join(f))
        .find(|p| p.exists())
        .unwrap_or_else(|| run.join(WEIGHTS))
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpisodeLine {
    pub episode: u64,
    pub step: u64,
    #[serde(rename = "return")]
    pub ret: f32,
    pub distance_m: f32,
    pub steps: u32,
    pub env: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct StepLine {
    pub step: u64,
    pub loss: Option<f32>,
    /// The auxiliary depth loss, in runs that train one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aux_loss: Option<f32>,
    pub greedy: f32,
    pub steps_per_s: f32,
    pub return_ma: Option<f32>,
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
        let state = dir.state().ok();
        match (&state, resume) {
            (Some(s), false) if !s.finished => {
                bail!("{} holds an unfinished run (step {}): pass --resume to continue it, or choose another --out", path.display(), s.step)
            }
            (Some(_), false) => bail!(
                "{} already holds a finished run; choose another --out or delete it",
                path.display()
            ),
            (None, true) if path.join(WEIGHTS).exists() => bail!(
                "{} has weights but no run state; cannot resume",
                path.display()
            ),
            _ => {}
        }
        std::fs::create_dir_all(path)
            .with_context(|| format!("cannot create run directory {}", path.display()))?;
        match &state {
            None => {
                std::fs::write(path.join(CONFIG), cfg.to_toml()?)
                    .context("writing the resolved config")?;
                for f in [EPISODES, STEPS, PROBES, CONFIRMS, BEST, POLICY] {
                    let _ = std::fs::remove_file(path.join(f));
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
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("no run state at {}", p.display()))?;
        serde_json::from_str(&text).with_context(|| format!("corrupt run state {}", p.display()))
    }

    /// Written beside and renamed, so a crash never leaves a half-written state.
    pub fn save_state(&self, s: &RunState) -> Result<()> {
        let tmp = self.path.join(format!("{STATE}.tmp"));
        std::fs::write(&tmp, serde_json::to_string_pretty(s)?)?;
        std::fs::rename(&tmp, self.path.join(STATE)).context("saving the run state")
    }

    pub fn config(&self) -> Result<Config> {
        let p = self.path.join(CONFIG);
        let text = std::fs::read_to_string(&p)
            .with_context(|| format!("no config in run {}", self.path.display()))?;
        Config::from_toml(&text, &[]).with_context(|| format!("in {}", p.display()))
    }

    fn append(&self, file: &str, line: &impl Serialize) -> Result<()> {
        let mut f = OpenOptions::new()
            .create(true)
            .append(true)
            .open(self.path.join(file))?;
        writeln!(f, "{}", serde_json::to_string(line)?)?;
        Ok(())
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

    /// Drops metric lines past `step` (written beside and renamed).
    fn truncate_metrics(&self, step: u64) -> Result<()> {
        #[derive(Deserialize)]
        struct At {
            step: u64,
        }
        for f in [EPISODES, STEPS, PROBES] {
            let p = self.path.join(f);
            let Ok(text) = std::fs::read_to_string(&p) else {
                continue;
            };
            let kept: String = text
                .lines()
                .filter(|l| serde_json::from_str::<At>(l).is_ok_and(|a| a.step <= step))
                .map(|l| format!("{l}\n"))
                .collect();
            if kept.len() != text.len() {
                let tmp = self.path.join(format!("{f}.tmp"));
                std::fs::write(&tmp, kept)?;
                std::fs::rename(&tmp, &p).with_context(|| format!("truncating {}", p.display()))?;
            }
        }
        Ok(())
    }
}

fn read_lines<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>> {
    let Ok(f) = File::open(path) else {
        return Ok(vec![]);
    };
    BufReader::new(f)
        .lines()
        .enumerate()
        .map(|(i, l)| {
            let l = l?;
            serde_json::from_str(&l)
                .with_context(|| format!("{}:{}: bad metrics line", path.display(), i + 1))
        })
        .collect()
}

/// Mean of the last `n` values.
pub fn moving_average(values: &[f32], n: usize) -> Option<f32> {
    if values.is_empty() || n == 0 {
        return None;
    }
    let tail = &values[values.len().saturating_sub(n)..];
    Some(tail.iter().sum::<f32>() / tail.len() as f32)
}

/// The highest mean of `n` consecutive values (the mean of all of them when there are fewer).
pub fn peak_moving_average(values: &[f32], n: usize) -> Option<f32> {
    if n == 0 || values.len() <= n {
        return moving_average(values, n);
    }
    let mut sum: f64 = values[..n].iter().map(|&v| v as f64).sum();
    let mut best = sum;
    for i in n..values.len() {
        sum += values[i] as f64 - values[i - n] as f64;
        best = best.max(sum);
    }
    Some((best / n as f64) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_moving_average_is_the_best_window() {
        let v = [1.0, 5.0, 5.0, 1.0, 1.0];
        assert_eq!(peak_moving_average(&v, 2), Some(5.0));
        assert_eq!(peak_moving_average(&v, 5), Some(2.6));
        assert_eq!(peak_moving_average(&v, 9), Some(2.6));
        assert_eq!(peak_moving_average(&v, 0), None);
        assert_eq!(peak_moving_average(&[], 3), None);
    }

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
            stop_reason: "interrupted".into(),
            ..RunState::start("meta", TrainType::E2e, &[])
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
