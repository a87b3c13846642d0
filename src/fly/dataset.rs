//! Every real flight as a dataset, in its run directory's `dataset/`: the frames as the network
//! saw them (`frames.bin`, input-size RGB, one after takeoff and one after every step), one
//! JSON line per step (`steps.jsonl`: the action, who chose it, reward, end, crash kind and
//! the drone's state), and `dataset.json` (frame size, actions). Written step by step and
//! flushed, so a flight cut short keeps what it flew. [`RecordedFlight`] replays a dataset as
//! an [`Environment`], so the trainer stores its steps exactly as it did in flight.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};

use crate::durable;
use crate::env::{Environment, Step};
use crate::tello::TelloState;

const DIR: &str = "dataset";
const FORMAT: u32 = 1;
/// The largest frame a dataset may declare (the paper's 227 x 227 is 51,529).
pub const MAX_FRAME_PIXELS: u64 = 4096 * 4096;
/// The most actions a dataset may declare.
pub const MAX_ACTIONS: usize = 1024;

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct DatasetInfo {
    pub format: u32,
    pub width: u32,
    pub height: u32,
    pub actions: usize,
}

impl DatasetInfo {
    /// The header of a dataset of `width` x `height` frames, in this navrl's format.
    pub fn new(width: u32, height: u32, actions: usize) -> DatasetInfo {
        DatasetInfo {
            format: FORMAT,
            width,
            height,
            actions,
        }
    }
}

/// The drone's state when a step ended (None: no fresh state).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StateRecord {
    pub h_cm: i32,
    pub yaw_deg: i32,
    pub pitch_deg: i32,
    pub roll_deg: i32,
    pub tof_cm: i32,
    pub battery: i32,
    pub speed_dm_s: [i32; 3],
}

impl From<&TelloState> for StateRecord {
    fn from(s: &TelloState) -> Self {
        StateRecord {
            h_cm: s.h,
            yaw_deg: s.yaw,
            pitch_deg: s.pitch,
            roll_deg: s.roll,
            tof_cm: s.tof,
            battery: s.bat,
            speed_dm_s: [s.vgx, s.vgy, s.vgz],
        }
    }
}

/// Who ended an episode.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum CrashKind {
    /// The drone's reply and state showed it.
    Hit,
    /// The operator marked it.
    Marked,
}

/// One step: frame `step` before it, frame `step + 1` after it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StepRecord {
    pub step: u64,
    pub action: usize,
    /// The operator flew it (kept in the replay for good).
    pub expert: bool,
    pub reward: f32,
    pub done: bool,
    pub crash: Option<CrashKind>,
    pub distance_m: f32,
    pub episode_m: f32,
    /// Seconds since takeoff.
    pub t_s: f64,
    pub state: Option<StateRecord>,
}

/// Writes a flight's dataset as it flies.
pub struct Recorder {
    frames: BufWriter<File>,
    steps: BufWriter<File>,
    frame_bytes: usize,
}

impl Recorder {
    /// Starts `out/dataset/` with the frame seen at takeoff.
    pub fn create(out: &Path, info: &DatasetInfo, first: &[u8]) -> Result<Recorder> {
        let dir = out.join(DIR);
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        durable::write_file(
            dir.join("dataset.json"),
            serde_json::to_string_pretty(info)?.as_bytes(),
        )?;
        let open = |name: &str| -> Result<BufWriter<File>> {
            let p = dir.join(name);
            Ok(BufWriter::new(File::create(&p).with_context(|| {
                format!("cannot write {}", p.display())
            })?))
        };
        let mut r = Recorder {
            frames: open("frames.bin")?,
            steps: open("steps.jsonl")?,
            frame_bytes: (info.width * info.height * 3) as usize,
        };
        r.frame(first)?;
        Ok(r)
    }

    fn frame(&mut self, rgb: &[u8]) -> Result<()> {
        ensure!(
            rgb.len() == self.frame_bytes,
            "a {}-byte frame in a dataset of {}-byte frames",
            rgb.len(),
            self.frame_bytes
        );
        self.frames.write_all(rgb)?;
        self.frames.flush()?;
        Ok(())
    }

    /// One step and the frame it ended on (the frame first: a cut-off step is never half
    /// written into the steps).
    pub fn step(&mut self, rec: &StepRecord, after: &[u8]) -> Result<()> {
        self.frame(after)?;
        writeln!(self.steps, "{}", serde_json::to_string(rec)?)?;
        self.steps.flush()?;
        Ok(())
    }
}

/// A recorded flight, replayed: its observation is the frame the drone saw, and each step must
/// fly the recorded action and returns the recorded outcome.
pub struct RecordedFlight {
    pub dir: PathBuf,
    pub info: DatasetInfo,
    pub steps: Vec<StepRecord>,
    frames: Vec<u8>,
    cursor: usize,
}

impl RecordedFlight {
    /// Opens `dir/dataset` (or `dir` itself when it is the dataset folder).
    pub fn open(dir: &Path) -> Result<RecordedFlight> {
        let d = if dir.join(DIR).is_dir() {
            dir.join(DIR)
        } else {
            dir.to_path_buf()
        };
        let read = |name: &str| -> Result<Vec<u8>> {
            let p = d.join(name);
            std::fs::read(&p).with_context(|| {
                format!(
                    "cannot read {} (record a flight with `navrl fly --tello`)",
                    p.display()
                )
            })
        };
        Self::parse(
            &d,
            &read("dataset.json")?,
            &read("steps.jsonl")?,
            read("frames.bin")?,
        )
    }

    /// A dataset from its three files' bytes (`dir` names it in errors). Every size and index
    /// in them is checked: a frame size past [`MAX_FRAME_PIXELS`], an action outside the
    /// dataset's actions or too few frames is an error, not a panic later.
    pub fn parse(dir: &Path, info: &[u8], steps: &[u8], frames: Vec<u8>) -> Result<RecordedFlight> {
        let d = dir;
        let info: DatasetInfo = serde_json::from_slice(info)
            .with_context(|| format!("{}: dataset.json", d.display()))?;
        if info.format != FORMAT {
            bail!(
                "{}: dataset format {}, this navrl reads {FORMAT}",
                d.display(),
                info.format
            );
        }
        let pixels = (info.width as u64) * (info.height as u64);
        ensure!(
            (1..=MAX_FRAME_PIXELS).contains(&pixels) && (1..=MAX_ACTIONS).contains(&info.actions),
            "{}: dataset.json: a {} x {} frame and {} actions (at most {MAX_FRAME_PIXELS} pixels and {MAX_ACTIONS} actions)",
            d.display(),
            info.width,
            info.height,
            info.actions
        );
        let text = String::from_utf8_lossy(steps);
        let mut records = vec![];
        // A line cut short by a kill mid-write is the flight's end, not an error.
        for (k, line) in durable::complete_lines(&text)
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let rec: StepRecord = serde_json::from_str(line)
                .with_context(|| format!("{}: steps.jsonl line {}", d.display(), k + 1))?;
            ensure!(
                rec.action < info.actions,
                "{}: steps.jsonl line {}: action {} of {}",
                d.display(),
                k + 1,
                rec.action,
                info.actions
            );
            records.push(rec);
        }
        let fb = pixels as usize * 3;
        ensure!(
            frames.len() / fb > records.len(),
            "{}: {} frames for {} steps (one more frame than steps is needed)",
            d.display(),
            frames.len() / fb,
            records.len()
        );
        Ok(RecordedFlight {
            dir: d.to_path_buf(),
            info,
            steps: records,
            frames,
            cursor: 0,
        })
    }

    /// The recorded step the next call to `step` replays.
    pub fn next_step(&self) -> Option<&StepRecord> {
        self.steps.get(self.cursor)
    }
}

impl Environment for RecordedFlight {
    fn num_envs(&self) -> usize {
        1
    }

    fn num_actions(&self) -> usize {
        self.info.actions
    }

    fn frame_size(&self) -> (u32, u32) {
        (self.info.width, self.info.height)
    }

    fn observation(&self, _i: usize) -> &[u8] {
        let fb = (self.info.width * self.info.height * 3) as usize;
        &self.frames[self.cursor * fb..(self.cursor + 1) * fb]
    }

    fn step(&mut self, actions: &[usize]) -> Result<Vec<Step>> {
        let rec = self
            .steps
            .get(self.cursor)
            .with_context(|| format!("{}: the flight has no more steps", self.dir.display()))?;
        if actions != [rec.action] {
            bail!(
                "{}: step {} flew action {}, not {actions:?}",
                self.dir.display(),
                rec.step,
                rec.action
            );
        }
        let step = Step {
            reward: rec.reward,
            done: rec.done,
            crash: None,
            distance_m: rec.distance_m,
            episode_m: rec.episode_m,
        };
        self.cursor += 1;
        Ok(vec![step])
    }
}
