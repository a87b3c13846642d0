//! The `navrl` command line: argument parsing and dispatch only.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use navrl::config::Config;
use navrl::fly::StopReason;
use navrl::model::TrainType;
use navrl::pipeline::{commands, model_info, profile, report, sim_tools};
use navrl::tello::fake::FakeOptions;

#[derive(Parser)]
#[command(
    name = "navrl",
    version,
    about = "Deep-RL indoor drone navigation with transfer learning"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Args, Clone)]
struct ConfigArgs {
    /// A built-in preset (paper, cpu, tiny) or a path to a TOML config.
    #[arg(long, short, alias = "preset", default_value = "cpu")]
    config: String,
    /// Override a config key, e.g. --set camera.width=128 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    overrides: Vec<String>,
}

impl ConfigArgs {
    fn load(&self) -> Result<Config> {
        Config::load(&self.config, &self.overrides)
    }
}

#[derive(Subcommand)]
enum Command {
    /// List the environment library: sizes, texture mix, start poses.
    Envs(ConfigArgs),
    /// The network's layers, and trainable weights and MAC per train type.
    Model(ConfigArgs),
    /// Render RGB, depth and a top-down map of an environment's start pose as PNG.
    Render {
        #[command(flatten)]
        cfg: ConfigArgs,
        #[arg(long)]
        env: String,
        #[arg(long, default_value_t = 0)]
        start: usize,
        #[arg(long, default_value = "out")]
        out: PathBuf,
    },
    /// Offline phase (Algorithm 1): one network trained on the meta environments in turn.
    TrainMeta {
        #[command(flatten)]
        cfg: ConfigArgs,
        #[arg(long, default_value = "runs/meta")]
        out: PathBuf,
        /// Continue an interrupted run from its last checkpoint.
        #[arg(long)]
        resume: bool,
    },
    /// Online phase: start from meta weights, train only what the train type says, in one env.
    Finetune {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// The meta run (its best.safetensors when it probed, else weights.safetensors); with
        /// --from-flights, the run or weights file to start from.
        #[arg(long, default_value = "runs/meta")]
        meta: PathBuf,
        #[arg(long, required_unless_present = "from_flights")]
        env: Option<String>,
        /// Fine-tune off the drone from recorded flights (run directories of `navrl fly`).
        #[arg(long, num_args = 1.., conflicts_with_all = ["env", "resume", "threshold_from"])]
        from_flights: Vec<PathBuf>,
        /// With --from-flights: training iterations (mini-batches) over their transitions.
        #[arg(long, default_value_t = 1000)]
        iterations: u64,
        /// e2e, last4, last3, last2 (any lastK, K = 1..5).
        #[arg(long, default_value = "last2")]
        train_type: String,
        /// normal, dilated or rotated.
        #[arg(long, default_value = "normal")]
        action_space: String,
        /// Default: runs/<env>-<action space>-<train type>.
        #[arg(long)]
        out: Option<PathBuf>,
        /// An e2e run whose peak moving-average return this run must reach (default: the sibling e2e run, if finished).
        #[arg(long)]
        threshold_from: Option<PathBuf>,
        #[arg(long)]
        resume: bool,
    },
    /// Mean Safe Flight of a run's weights, beside a random policy, from fixed start poses.
    EvalMsf {
        #[command(flatten)]
        cfg: ConfigArgs,
        #[arg(long, required_unless_present = "flights")]
        run: Option<PathBuf>,
        #[arg(long, required_unless_present = "flights")]
        env: Option<String>,
        /// Real-hallway MSF from recorded flights' flights.csv (run directories of `navrl fly`).
        #[arg(long, num_args = 1.., conflicts_with_all = ["run", "env", "record"])]
        flights: Vec<PathBuf>,
        #[arg(long)]
        starts: Option<usize>,
        /// Also record the flight from start 0 as a GIF (frame, Q heat map, trajectory).
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// The main job: train-meta, finetune e2e and last2, eval-msf, and a comparison table.
    Pipeline {
        #[command(flatten)]
        cfg: ConfigArgs,
        #[arg(long, default_value = "condo")]
        env: String,
        #[arg(long, default_value = "runs/pipeline")]
        out: PathBuf,
        #[arg(long)]
        resume: bool,
    },
    /// The paper's experiment matrix: runs what is missing, then the MSF table and plots.
    Experiment {
        #[command(flatten)]
        cfg: ConfigArgs,
        #[arg(long, default_value = "runs/experiment")]
        out: PathBuf,
        /// Rows as env:action-space, comma-separated (default: the paper's five).
        #[arg(long)]
        rows: Option<String>,
        #[arg(long)]
        resume: bool,
    },
    /// Fly a policy on a DJI Tello (or `navrl fake-tello`), optionally fine-tuning in flight.
    Fly {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Fly a Tello over its UDP SDK at fly.drone (the only drone supported).
        #[arg(long)]
        tello: bool,
        /// Weights of the 3-action network (e.g. runs/meta-tello/weights.safetensors).
        #[arg(long)]
        checkpoint: PathBuf,
        /// Fine-tune in flight with this train type (the paper: last2); default: no learning.
        #[arg(long)]
        train_type: Option<String>,
        /// The drone's address, overriding fly.drone (e.g. 127.0.0.1:9889 for the emulator).
        #[arg(long)]
        drone: Option<std::net::SocketAddr>,
        #[arg(long, default_value = "runs/fly")]
        out: PathBuf,
        /// Land after this many steps.
        #[arg(long)]
        max_steps: Option<u64>,
        /// Land after this many crashes.
        #[arg(long)]
        episodes: Option<u64>,
        /// Operator keys as "step:key,..." instead of the keyboard (rehearsals, tests).
        #[arg(long, hide = true)]
        keys: Option<String>,
        /// Fault injection for tests: panic inside the flight loop at this step.
        #[arg(long, hide = true)]
        inject_panic_at: Option<u64>,
    },
    /// An emulated Tello on loopback, flying through a simulator environment.
    FakeTello {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Environment of the library to fly in; "flat" is an endless empty floor.
        #[arg(long, default_value = "condo")]
        env: String,
        #[arg(long, default_value_t = 0)]
        start: usize,
        /// Command port on 127.0.0.1 (djitellopy binds 8889 itself, so pick another for it).
        #[arg(long, default_value_t = 8889)]
        port: u16,
        /// Where the state stream and the video go.
        #[arg(long, default_value = "127.0.0.1:8890")]
        state_to: String,
        #[arg(long, default_value = "127.0.0.1:11111")]
        video_to: String,
        /// Video size WIDTHxHEIGHT and frame rate (the real drone: 960x720 at 30).
        #[arg(long, default_value = "960x720")]
        video_size: String,
        #[arg(long, default_value_t = 30.0)]
        fps: f32,
        /// Faults: fraction of replies dropped (the command still executes), reply latency,
        /// silence (nothing heard or sent) after N commands.
        #[arg(long, default_value_t = 0.0)]
        drop: f64,
        #[arg(long, default_value_t = 0)]
        latency_ms: u64,
        #[arg(long)]
        silent_after: Option<usize>,
        /// Fraction of commands lost on their way (never executed).
        #[arg(long, default_value_t = 0.0)]
        drop_commands: f64,
        /// A one-way fade after N commands: commands still execute, nothing comes back.
        #[arg(long)]
        fade_after: Option<usize>,
        /// The answer to a move that hits something: error, silent or ok.
        #[arg(long, default_value = "error")]
        collision: navrl::tello::fake::CollisionReply,
        /// A hit stops the motors: the drone drops to the floor (h = 0).
        #[arg(long)]
        hit_stops_motors: bool,
        /// Battery at start (percent) and drain per minute of flight.
        #[arg(long, default_value_t = 87.0)]
        battery: f32,
        #[arg(long, default_value_t = 0.0)]
        drain_per_min: f32,
        /// Answer moves at once instead of after flying them (faster rehearsals).
        #[arg(long)]
        instant: bool,
    },
    /// Regenerate a run's (or a folder of runs') tables and return plots from its files.
    Report {
        dir: PathBuf,
        /// Moving-average window over episodes.
        #[arg(long, default_value_t = 20)]
        window: usize,
    },
    /// The compute-cost table per train type (paper's path and navrl's cached path).
    Profile {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Training iterations per case (the paper: K = 500).
        #[arg(long, default_value_t = 500)]
        iterations: usize,
        #[arg(long, default_value = "runs/profile")]
        out: PathBuf,
    },
    /// One profile case in its own process (used by `profile`; prints JSON).
    #[command(hide = true)]
    ProfileCase {
        #[command(flatten)]
        cfg: ConfigArgs,
        #[arg(long)]
        train_type: String,
        #[arg(long)]
        iterations: usize,
        #[arg(long)]
        cached: bool,
    },
    /// Fly a list of actions from a start pose; writes the frames as a GIF (or a PNG strip).
    Drive {
        #[command(flatten)]
        cfg: ConfigArgs,
        #[arg(long)]
        env: String,
        #[arg(long, default_value_t = 0)]
        start: usize,
        /// Comma-separated action indices (perception space: row * N + column; 12 = straight).
        #[arg(long, value_delimiter = ',')]
        actions: Vec<usize>,
        /// Output .gif (animated) or .png (strip).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Envs(cfg) => print!("{}", sim_tools::envs_table(&cfg.load()?)?),
        Command::Model(cfg) => print!("{}", model_info::model_table(&cfg.load()?)?),
        Command::Render {
            cfg,
            env,
            start,
            out,
        } => {
            for p in sim_tools::render_start(&cfg.load()?, &env, start, &out)? {
                println!("wrote {}", p.display());
            }
        }
        Command::TrainMeta { cfg, out, resume } => {
            let s = commands::train_meta(&cfg.load()?, &out, resume)?;
            println!(
                "meta: {} steps, {} episodes in {:.0} s ({}); weights in {}",
                s.step,
                s.episodes,
                s.train_s,
                s.stop_reason,
                out.display()
            );
        }
        Command::Finetune {
            cfg,
            meta,
            env,
            from_flights,
            iterations,
            train_type,
            action_space,
            out,
            threshold_from,
            resume,
        } => {
            let tt: TrainType = train_type.parse()?;
            let Some(env) = env else {
                let checkpoint = if meta.is_dir() {
                    navrl::pipeline::run_dir::policy_weights(&meta)
                } else {
                    meta
                };
                let out = out.unwrap_or_else(|| PathBuf::from(format!("runs/from-flights-{tt}")));
                let s = navrl::fly::from_flights::finetune_from_flights(
                    &cfg.load()?,
                    &navrl::fly::from_flights::FromFlightsArgs {
                        checkpoint: &checkpoint,
                        flights: &from_flights,
                        train_type: tt,
                        iterations,
                        out: &out,
                    },
                )?;
                println!(
                    "{tt} from {} flights: {} transitions ({} the operator's), {iterations} iterations, loss {:?} -> {:?}; weights in {}",
                    from_flights.len(),
                    s.transitions,
                    s.expert,
                    s.first_loss,
                    s.last_loss,
                    s.weights.display()
                );
                return Ok(());
            };
            let mut overrides = cfg.overrides.clone();
            overrides.push(format!("actions.variant={action_space}"));
            let config = ConfigArgs {
                config: cfg.config,
                overrides,
            }
            .load()?;
            let out =
                out.unwrap_or_else(|| PathBuf::from(format!("runs/{env}-{action_space}-{tt}")));
            let sibling = out.with_file_name(format!("{env}-{action_space}-e2e"));
            let threshold_from = threshold_from.or_else(|| {
                (tt != TrainType::E2e && commands::finished_e2e(&sibling).is_ok())
                    .then_some(sibling)
            });
            let args = commands::FinetuneArgs {
                meta: &meta,
                env: &env,
                train_type: tt,
                out: &out,
                resume,
                threshold_from: threshold_from.as_deref(),
            };
            let s = commands::finetune(&config, &args)?;
            println!(
                "{tt} on {env}: {} steps, {} episodes in {:.0} s ({}); weights in {}",
                s.step,
                s.episodes,
                s.train_s,
                s.stop_reason,
                out.display()
            );
        }
        Command::EvalMsf {
            cfg,
            run,
            env,
            flights,
            starts,
            record,
        } => {
            let (Some(run), Some(env)) = (run, env) else {
                let (m, open) = navrl::fly::from_flights::real_msf(&flights)?;
                println!(
                    "real-hallway MSF over {} flights: {:.2} m (std {:.2} m, {} crash-ended episodes; {open} cut short by a landing, not counted)",
                    flights.len(),
                    m.mean,
                    m.std,
                    m.distances.len()
                );
                return Ok(());
            };
            let config = cfg.load()?;
            let n = starts.unwrap_or(config.eval.starts);
            println!("{}", commands::MSF_HEADER);
            println!(
                "{}",
                commands::msf_line(
                    &run.display().to_string(),
                    &commands::msf_of(&config, Some(&run), &env, n)?
                )
            );
            println!(
                "{}",
                commands::msf_line("random", &commands::msf_of(&config, None, &env, n)?)
            );
            if let Some(gif) = record {
                let (model, _) = commands::load_policy(&config, &run)?;
                let (d, steps) =
                    navrl::pipeline::record::record_flight(&config, &env, &model, 0, 2000, &gif)?;
                println!("recorded {steps} steps ({d:.1} m) to {}", gif.display());
            }
        }
        Command::Pipeline {
            cfg,
            env,
            out,
            resume,
        } => {
            print!("{}", commands::pipeline(&cfg.load()?, &out, &env, resume)?);
        }
        Command::Experiment {
            cfg,
            out,
            rows,
            resume,
        } => {
            use navrl::pipeline::experiment;
            let rows = match rows {
                Some(r) => experiment::parse_rows(&r)?,
                None => experiment::PAPER_ROWS
                    .iter()
                    .map(|(e, v)| (e.to_string(), *v))
                    .collect(),
            };
            print!(
                "{}",
                experiment::experiment(&cfg.load()?, &out, &rows, resume)?
            );
        }
        Command::Report { dir, window } => {
            print!("{}", report::report(&dir, window)?);
            println!(
                "wrote {}/report.md and returns.png (and probes.png for probing runs)",
                dir.display()
            );
        }
        Command::Profile {
            cfg,
            iterations,
            out,
        } => {
            print!(
                "{}",
                profile::profile(&cfg.config, &cfg.overrides, iterations, &out)?
            );
            println!(
                "\nwrote {}/profile.md, profile.csv and profile.png",
                out.display()
            );
        }
        Command::ProfileCase {
            cfg,
            train_type,
            iterations,
            cached,
        } => {
            let r = profile::run_case(&cfg.load()?, train_type.parse()?, cached, iterations)?;
            println!("{}", serde_json::to_string(&r)?);
        }
        Command::Fly {
            cfg,
            tello,
            checkpoint,
            train_type,
            drone,
            out,
            max_steps,
            episodes,
            keys,
            inject_panic_at,
        } => {
            if !tello {
                bail!("fly needs --tello (the simulator's flights are `navrl eval-msf`)");
            }
            let mut config = cfg.load()?;
            if let Some(d) = drone {
                config.fly.drone = d;
            }
            let train_type = train_type.map(|t| t.parse()).transpose()?;
            let s = navrl::fly::fly(
                &config,
                &navrl::fly::FlyArgs {
                    checkpoint: &checkpoint,
                    train_type,
                    out: &out,
                    max_steps,
                    episodes,
                    keys: keys.as_deref(),
                    inject_panic_at,
                },
            )?;
            println!(
                "{} steps; {} crashes; safe flights (m): {:?}; last episode {:.1} m (not crashed)",
                s.steps,
                s.flights_m.len(),
                s.flights_m,
                s.open_m
            );
            if let Some(m) = s.msf() {
                println!("mean safe flight: {m:.2} m");
            }
            if let Some(c) = &s.checkpoint {
                println!(
                    "fine-tuned weights in {} ({} expert steps kept)",
                    c.display(),
                    s.expert_steps
                );
            }
            println!("flight log in {}", out.display());
            let landed = if s.landed {
                "landed"
            } else {
                "landing NOT confirmed"
            };
            match s.stop {
                StopReason::LinkLost(_) | StopReason::Failure(_) => {
                    bail!("the flight ended by {} ({landed})", s.stop)
                }
                _ => println!("the flight ended by {} ({landed})", s.stop),
            }
        }
        Command::FakeTello {
            cfg,
            env,
            start,
            port,
            state_to,
            video_to,
            video_size,
            fps,
            drop,
            latency_ms,
            silent_after,
            drop_commands,
            fade_after,
            collision,
            hit_stops_motors,
            battery,
            drain_per_min,
            instant,
        } => {
            let (w, h) = video_size
                .split_once('x')
                .and_then(|(w, h)| Some((w.parse().ok()?, h.parse().ok()?)))
                .with_context(|| format!("--video-size {video_size:?} is not WIDTHxHEIGHT"))?;
            let addr = |s: &str| -> Result<std::net::SocketAddr> {
                s.parse()
                    .with_context(|| format!("{s:?} is not an address:port"))
            };
            let opts = FakeOptions {
                bind: ([127, 0, 0, 1], port).into(),
                video_to: Some(addr(&video_to)?),
                video_size: (w, h),
                video_fps: fps,
                drop_replies: drop,
                latency: std::time::Duration::from_millis(latency_ms),
                silent_after,
                drop_commands,
                fade_after,
                collision_reply: collision,
                hit_stops_motors,
                battery,
                drain_per_min,
                realtime: !instant,
                ..FakeOptions::default()
            };
            navrl::fly::emulator::serve(&cfg.load()?, &env, start, addr(&state_to)?, opts)?;
        }
        Command::Drive {
            cfg,
            env,
            start,
            actions,
            out,
        } => {
            let r = sim_tools::drive(&cfg.load()?, &env, start, &actions, out.as_deref())
                .context("drive failed")?;
            println!(
                "steps: {}  distance: {:.2} m  return: {:.3}",
                r.steps, r.distance_m, r.total_reward
            );
            match r.crash {
                Some(c) => println!("crashed: {c:?}"),
                None => println!("no crash"),
            }
            if let Some(p) = out {
                println!("wrote {}", p.display());
            }
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    // Mesa's Vulkan loader complains on every device open when this is unset (headless).
    if std::env::var_os("XDG_RUNTIME_DIR").is_none() {
        std::env::set_var("XDG_RUNTIME_DIR", std::env::temp_dir());
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
