//! The command line as clap types: every flag parsed into its typed value here, once (train
//! types, action spaces, addresses, sizes), so the commands never parse text.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::str::FromStr;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use navrl::config::Config;
use navrl::env::ActionVariant;
use navrl::model::TrainType;
use navrl::tello::fake::CollisionReply;

#[derive(Parser)]
#[command(
    name = "navrl",
    version,
    about = "Deep-RL indoor drone navigation with transfer learning"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// The config every command but `report` reads.
#[derive(Args, Clone)]
pub struct ConfigArgs {
    /// A built-in preset (paper, cpu, tiny, tello) or a path to a TOML config.
    #[arg(long, short, alias = "preset", default_value = "cpu")]
    pub config: String,
    /// Override a config key, e.g. --set camera.width=128 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

impl ConfigArgs {
    pub fn load(&self) -> Result<Config> {
        Config::load(&self.config, &self.overrides)
    }
}

/// A start pose of a library environment.
#[derive(Args, Clone)]
pub struct StartArgs {
    #[arg(long)]
    pub env: String,
    #[arg(long, default_value_t = 0)]
    pub start: usize,
}

/// WIDTHxHEIGHT.
#[derive(Debug, Clone, Copy)]
pub struct Size(pub u32, pub u32);

impl FromStr for Size {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        s.split_once('x')
            .and_then(|(w, h)| Some(Size(w.parse().ok()?, h.parse().ok()?)))
            .with_context(|| format!("{s:?} is not WIDTHxHEIGHT"))
    }
}

#[derive(Subcommand)]
pub enum Command {
    /// List the environment library: sizes, texture mix, start poses.
    Envs(ConfigArgs),
    /// The network's layers, and trainable weights and MAC per train type.
    Model(ConfigArgs),
    /// Render RGB, depth and a top-down map of an environment's start pose as PNG.
    Render(RenderArgs),
    /// Write a world (boxes, meshes or both) as one binary glTF with its textures.
    ExportMesh(ExportMeshArgs),
    /// Offline phase (Algorithm 1): one network trained on the meta environments in turn.
    TrainMeta(TrainMetaArgs),
    /// Online phase: start from meta weights, train only what the train type says, in one env.
    Finetune(FinetuneArgs),
    /// Mean Safe Flight of a run's weights, beside a random policy, from fixed start poses.
    EvalMsf(EvalMsfArgs),
    /// The main job: train-meta, finetune e2e and last2, eval-msf, and a comparison table.
    Pipeline(PipelineArgs),
    /// The paper's experiment matrix: runs what is missing, then the MSF table and plots.
    Experiment(ExperimentArgs),
    /// Fly a policy on a DJI Tello (or `navrl fake-tello`), optionally fine-tuning in flight.
    Fly(FlyArgs),
    /// An emulated Tello on loopback, flying through a simulator environment.
    FakeTello(FakeTelloArgs),
    /// Regenerate a run's (or a folder of runs') tables and return plots from its files.
    Report(ReportArgs),
    /// The compute-cost table per train type (paper's path and navrl's cached path).
    Profile(ProfileArgs),
    /// One profile case in its own process (used by `profile`; prints JSON).
    #[command(hide = true)]
    ProfileCase(ProfileCaseArgs),
    /// Fly a list of actions from a start pose; writes the frames as a GIF (or a PNG strip).
    Drive(DriveArgs),
    /// A run's policy (or a checkpoint) as an ONNX graph: uint8 frames in, Q-values out.
    Export(ExportArgs),
}

#[derive(Args)]
pub struct ExportArgs {
    /// Where the ONNX model goes.
    #[arg(long, value_name = "OUT.onnx")]
    pub onnx: PathBuf,
    /// A run directory: its policy (policy.safetensors, else best, else the last weights).
    #[arg(
        long,
        required_unless_present = "checkpoint",
        conflicts_with = "checkpoint"
    )]
    pub run: Option<PathBuf>,
    /// A checkpoint file.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Also write N seeded frames (OUT.frames.u8) and navrl's Q-values for them (OUT.q.f32),
    /// for another runtime to be checked against.
    #[arg(long, hide = true, value_name = "N")]
    pub fixture: Option<usize>,
}

#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[command(flatten)]
    pub at: StartArgs,
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct ExportMeshArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[arg(long)]
    pub env: String,
    /// The .glb file to write.
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct TrainMetaArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[arg(long, default_value = "runs/meta")]
    pub out: PathBuf,
    /// Continue an interrupted run from its last checkpoint.
    #[arg(long)]
    pub resume: bool,
}

#[derive(Args)]
pub struct FinetuneArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// The meta run (its best.safetensors when it probed, else weights.safetensors); with
    /// --from-flights, the run or weights file to start from.
    #[arg(long, default_value = "runs/meta")]
    pub meta: PathBuf,
    #[arg(long, required_unless_present = "from_flights")]
    pub env: Option<String>,
    /// Fine-tune off the drone from recorded flights (run directories of `navrl fly`).
    #[arg(long, num_args = 1.., conflicts_with_all = ["env", "resume", "threshold_from"])]
    pub from_flights: Vec<PathBuf>,
    /// With --from-flights: training iterations (mini-batches) over their transitions.
    #[arg(long, default_value_t = 1000)]
    pub iterations: u64,
    /// e2e, last4, last3, last2 (any lastK, K = 1..5).
    #[arg(long, default_value = "last2")]
    pub train_type: TrainType,
    /// normal, dilated or rotated.
    #[arg(long, default_value = "normal")]
    pub action_space: ActionVariant,
    /// Default: runs/<env>-<action space>-<train type>.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// An e2e run whose peak moving-average return this run must reach (default: the sibling e2e run, if finished).
    #[arg(long)]
    pub threshold_from: Option<PathBuf>,
    #[arg(long)]
    pub resume: bool,
}

#[derive(Args)]
pub struct EvalMsfArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[arg(long, required_unless_present = "flights")]
    pub run: Option<PathBuf>,
    #[arg(long, required_unless_present = "flights")]
    pub env: Option<String>,
    /// Real-hallway MSF from recorded flights' flights.csv (run directories of `navrl fly`).
    #[arg(long, num_args = 1.., conflicts_with_all = ["run", "env", "record"])]
    pub flights: Vec<PathBuf>,
    #[arg(long)]
    pub starts: Option<usize>,
    /// Also record the flight from start 0 as a GIF (frame, Q heat map, trajectory).
    #[arg(long)]
    pub record: Option<PathBuf>,
}

#[derive(Args)]
pub struct PipelineArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[arg(long, default_value = "condo")]
    pub env: String,
    #[arg(long, default_value = "runs/pipeline")]
    pub out: PathBuf,
    #[arg(long)]
    pub resume: bool,
}

#[derive(Args)]
pub struct ExperimentArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[arg(long, default_value = "runs/experiment")]
    pub out: PathBuf,
    /// Rows as env:action-space, comma-separated (default: the paper's five).
    #[arg(long)]
    pub rows: Option<String>,
    /// Seeds as a dimension, e.g. 1,2,3: one meta run and every cell per seed, each seed in
    /// OUT/seed-<s>; the table gives 95 % intervals across them. Default: the config's seed,
    /// its runs directly in OUT.
    #[arg(long, value_delimiter = ',')]
    pub seeds: Vec<u64>,
    #[arg(long)]
    pub resume: bool,
    /// Print the job graph (stages, task counts, what each task trains) and exit.
    #[arg(long, conflicts_with = "task")]
    pub plan: bool,
    /// Run one task of the graph, STAGE:I (meta, e2e, lastk, report); without :I the index
    /// comes from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX.
    #[arg(long)]
    pub task: Option<String>,
    /// A run's claim not refreshed for this long belonged to a killed task: take it over.
    #[arg(long, default_value_t = 120)]
    pub claim_stale_s: u64,
    /// Hand the job graph to an engine: "slurm" writes OUT/slurm/<stage>.sbatch and submits
    /// them with sbatch, each stage after the last (afterok); "k8s" writes Indexed Job
    /// manifests (JSON) and apply.sh into OUT/k8s without applying them.
    #[arg(long, value_parser = ["slurm", "k8s"], conflicts_with_all = ["plan", "task"])]
    pub submit: Option<String>,
    /// Extra sbatch options for every stage, e.g. --sbatch-args=--partition=gpu (repeatable).
    #[arg(long, allow_hyphen_values = true)]
    pub sbatch_args: Vec<String>,
    /// With --submit k8s: the container image that has navrl on its PATH.
    #[arg(long, default_value = "navrl:latest")]
    pub image: String,
    /// With --submit k8s: the ReadWriteMany volume claim mounted at OUT in every task.
    #[arg(long, default_value = "navrl-runs")]
    pub volume_claim: String,
}

#[derive(Args)]
pub struct FlyArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Fly a Tello over its UDP SDK at fly.drone (the only drone supported).
    #[arg(long)]
    pub tello: bool,
    /// Weights of the 3-action network (e.g. runs/meta-tello/weights.safetensors).
    #[arg(long)]
    pub checkpoint: PathBuf,
    /// Fine-tune in flight with this train type (the paper: last2); default: no learning.
    #[arg(long)]
    pub train_type: Option<TrainType>,
    /// The drone's address, overriding fly.drone (e.g. 127.0.0.1:9889 for the emulator).
    #[arg(long)]
    pub drone: Option<SocketAddr>,
    #[arg(long, default_value = "runs/fly")]
    pub out: PathBuf,
    /// Land after this many steps.
    #[arg(long)]
    pub max_steps: Option<u64>,
    /// Land after this many crashes.
    #[arg(long)]
    pub episodes: Option<u64>,
    /// Operator keys as "step:key,..." instead of the keyboard (rehearsals, tests).
    #[arg(long, hide = true)]
    pub keys: Option<String>,
    /// Fault injection for tests: panic inside the flight loop at this step.
    #[arg(long, hide = true)]
    pub inject_panic_at: Option<u64>,
}

#[derive(Args)]
pub struct FakeTelloArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Environment of the library to fly in; "flat" is an endless empty floor.
    #[arg(long, default_value = "condo")]
    pub env: String,
    #[arg(long, default_value_t = 0)]
    pub start: usize,
    /// Command port on 127.0.0.1 (djitellopy binds 8889 itself, so pick another for it).
    #[arg(long, default_value_t = 8889)]
    pub port: u16,
    /// Where the state stream and the video go.
    #[arg(long, default_value = "127.0.0.1:8890")]
    pub state_to: SocketAddr,
    #[arg(long, default_value = "127.0.0.1:11111")]
    pub video_to: SocketAddr,
    /// Video size WIDTHxHEIGHT and frame rate (the real drone: 960x720 at 30).
    #[arg(long, default_value = "960x720")]
    pub video_size: Size,
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Faults: fraction of replies dropped (the command still executes), reply latency,
    /// silence (nothing heard or sent) after N commands.
    #[arg(long, default_value_t = 0.0)]
    pub drop: f64,
    #[arg(long, default_value_t = 0)]
    pub latency_ms: u64,
    #[arg(long)]
    pub silent_after: Option<usize>,
    /// Fraction of commands lost on their way (never executed).
    #[arg(long, default_value_t = 0.0)]
    pub drop_commands: f64,
    /// A one-way fade after N commands: commands still execute, nothing comes back.
    #[arg(long)]
    pub fade_after: Option<usize>,
    /// The answer to a move that hits something: error, silent or ok.
    #[arg(long, default_value = "error")]
    pub collision: CollisionReply,
    /// A hit stops the motors: the drone drops to the floor (h = 0).
    #[arg(long)]
    pub hit_stops_motors: bool,
    /// Battery at start (percent) and drain per minute of flight.
    #[arg(long, default_value_t = 87.0)]
    pub battery: f32,
    #[arg(long, default_value_t = 0.0)]
    pub drain_per_min: f32,
    /// Answer moves at once instead of after flying them (faster rehearsals).
    #[arg(long)]
    pub instant: bool,
}

#[derive(Args)]
pub struct ReportArgs {
    /// A run, a folder of runs, or an experiment folder (its MSF tables merged from whatever
    /// has finished).
    pub dir: PathBuf,
    /// Moving-average window over episodes [default: an experiment's finetune.return_window,
    /// else 20].
    #[arg(long)]
    pub window: Option<usize>,
}

#[derive(Args)]
pub struct ProfileArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Training iterations per case (the paper: K = 500).
    #[arg(long, default_value_t = 500)]
    pub iterations: usize,
    #[arg(long, default_value = "runs/profile")]
    pub out: PathBuf,
}

#[derive(Args)]
pub struct ProfileCaseArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[arg(long)]
    pub train_type: TrainType,
    #[arg(long)]
    pub iterations: usize,
    #[arg(long)]
    pub cached: bool,
    /// The on-board loop (act on one frame, then one training step) instead of training alone.
    #[arg(long)]
    pub onboard: bool,
}

#[derive(Args)]
pub struct DriveArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    #[command(flatten)]
    pub at: StartArgs,
    /// Comma-separated action indices (perception space: row * N + column; 12 = straight).
    #[arg(long, value_delimiter = ',')]
    pub actions: Vec<usize>,
    /// Output .gif (animated) or .png (strip).
    #[arg(long)]
    pub out: Option<PathBuf>,
}
