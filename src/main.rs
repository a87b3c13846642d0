//! The `navrl` command line: parse the flags into typed values, run one command.

#![deny(unsafe_code)]

mod cli;

use std::process::ExitCode;

use anyhow::Result;
use clap::Parser;
use cli::commands as run;
use cli::flags::{Cli, Command};

fn dispatch(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Envs(a) => run::envs(a),
        Command::Model(a) => run::model(a),
        Command::Render(a) => run::render(a),
        Command::ExportMesh(a) => run::export_mesh(a),
        Command::TrainMeta(a) => run::train_meta(a),
        Command::Finetune(a) => run::finetune(a),
        Command::EvalMsf(a) => run::eval_msf(a),
        Command::Pipeline(a) => run::pipeline(a),
        Command::Experiment(a) => run::experiment(a),
        Command::Fly(a) => run::fly(a),
        Command::FakeTello(a) => run::fake_tello(a),
        Command::Report(a) => run::report(a),
        Command::Profile(a) => run::profile(a),
        Command::ProfileCase(a) => run::profile_case(a),
        Command::Drive(a) => run::drive(a),
        Command::Export(a) => run::export(a),
    }
}

fn main() -> ExitCode {
    navrl::model::keep_large_blocks();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    match dispatch(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
