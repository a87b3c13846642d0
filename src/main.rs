//! The `navrl` command line: argument parsing and dispatch only.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use navrl::config::Config;
use navrl::pipeline::sim_tools;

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
    #[arg(long, short, default_value = "cpu")]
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
