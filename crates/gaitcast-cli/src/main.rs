//! `gaitcast`: the one binary of the platform. It parses arguments and turns library errors into
//! messages and exit codes; all the work lives in the library crates.

mod cmd;
mod progress;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// User-tailored walking-mode forecasting for exosuits: data, experiments, registry, reports
/// and the suit bridge.
#[derive(Parser)]
#[command(name = "gaitcast", version, about, long_about = None)]
struct Cli {
    /// Progress bars: on a terminal (auto), never (plain lines, as in a log), or always.
    #[arg(long, value_enum, global = true, default_value_t)]
    progress: progress::ProgressMode,
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size of the largest variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Import, generate, describe and verify canonical gait datasets.
    #[command(subcommand)]
    Data(cmd::data::DataCommand),
    /// Validate experiment specs and print their plans (runs, done, pending).
    Check(cmd::experiment::CheckArgs),
    /// Plan and execute an experiment; finished runs are never recomputed.
    Run(cmd::experiment::RunArgs),
    /// Where every run of an experiment stands: done / failed / running / pending, with the
    /// Slurm state and log of its newest array task.
    Status(cmd::slurm::StatusArgs),
    /// Cancel the live Slurm tasks of an experiment's submissions.
    Cancel(cmd::slurm::StatusArgs),
    /// One Slurm array task: exactly one run of a submission's manifest (used by job.sh).
    #[command(hide = true)]
    SlurmTask(cmd::slurm::TaskArgs),
    /// Declare an experiment's claims before its results (`experiment declare`), or show how
    /// each claim stands (`experiment claims`).
    #[command(subcommand)]
    Experiment(cmd::experiment::ExperimentCommand),
    /// Queue experiments for `gaitcast worker`.
    #[command(subcommand)]
    Queue(cmd::experiment::QueueCommand),
    /// Drain the queue.
    Worker(cmd::experiment::WorkerArgs),
    /// Run a read-only SQL query over the registry (views: runs, metrics, run_metrics,
    /// experiment_metrics, predictions, confusion, train_log, days, experiment_days, models, …).
    Query {
        /// The SQL statement.
        sql: String,
        #[arg(long, value_enum, default_value = "table")]
        format: cmd::registry::Format,
    },
    /// Render an experiment's HTML report (or every one, with an index), or a page comparing
    /// experiments, models or runs side by side (`--compare A B …`), from the registry.
    Report(cmd::report::ReportCmd),
    /// A read-only web page over the registry (loopback by default): experiments with their
    /// runs' live states and progress, their rendered reports and the comparison pages.
    Serve(cmd::serve::ServeArgs),
    /// Two runs key by key: config keys that differ, dataset and fingerprint, code version,
    /// metrics.
    Diff(cmd::diff::DiffArgs),
    /// Catalog upkeep.
    #[command(subcommand)]
    Registry(cmd::registry::RegistryCommand),
    /// The main job on embedded defaults: with the HuGaDB files beside the checkout, their
    /// import, the real-data quick experiment (4 leave-one-user-out folds, TCN vs RF), its suit
    /// replay, the reports and a printed headline; without them (or with --synthetic) the
    /// synthetic quick experiments.
    Quickstart(cmd::quickstart::QuickstartArgs),
    /// The lab's signing keys for model bundles, suits' own keys and their enrollment.
    #[command(subcommand)]
    Keys(cmd::bridge::KeysCommand),
    /// Model aliases (`model alias set production MODEL`), kept with their history.
    #[command(subcommand)]
    Model(cmd::model::ModelCommand),
    /// Publish a model to a suit, or a group of suits (optionally in stages), over zenoh and
    /// wait for each ack (recorded in the registry).
    Publish(cmd::bridge::PublishArgs),
    /// List suits, the model each serves and their deployment history.
    Suits(cmd::bridge::SuitsArgs),
    /// Re-publish a suit's previous model.
    Rollback(cmd::bridge::RollbackArgs),
    /// The suit runtime (`--device`), or `suit eval` to replay recordings offline.
    Suit(cmd::suit::SuitArgs),
    /// The lab's bridge service.
    #[command(subcommand)]
    Bridge(cmd::bridge::BridgeCommand),
}

fn success(ok: bool) -> ExitCode {
    if ok {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

/// The error and its causes, each cause said once: library errors often quote their source
/// in their own message already.
fn message(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.contains(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    progress::set_mode(cli.progress);
    let result = match cli.command {
        Command::Data(c) => cmd::data::run(c),
        Command::Check(a) => cmd::experiment::check(&a).map(|_| ExitCode::SUCCESS),
        Command::Run(a) => cmd::experiment::run(&a).map(|s| success(s.failed == 0)),
        Command::Status(a) => cmd::slurm::status(&a).map(success),
        Command::Cancel(a) => cmd::slurm::cancel(&a).map(|_| ExitCode::SUCCESS),
        Command::SlurmTask(a) => cmd::slurm::task(&a).map(success),
        Command::Experiment(c) => cmd::experiment::experiment(&c).map(|_| ExitCode::SUCCESS),
        Command::Queue(c) => cmd::experiment::queue_cmd(&c).map(|_| ExitCode::SUCCESS),
        Command::Worker(a) => cmd::experiment::worker(&a).map(success),
        Command::Query { sql, format } => {
            cmd::registry::query(&sql, format).map(|_| ExitCode::SUCCESS)
        }
        Command::Report(a) => cmd::report::run_cmd(&a).map(|_| ExitCode::SUCCESS),
        Command::Serve(a) => cmd::serve::run(&a).map(|_| ExitCode::SUCCESS),
        Command::Diff(a) => cmd::diff::run(&a).map(|_| ExitCode::SUCCESS),
        Command::Registry(c) => cmd::registry::run(&c).map(|_| ExitCode::SUCCESS),
        Command::Quickstart(a) => cmd::quickstart::run(a),
        Command::Keys(c) => cmd::bridge::keys(&c).map(|_| ExitCode::SUCCESS),
        Command::Model(c) => cmd::model::run(&c).map(|_| ExitCode::SUCCESS),
        Command::Publish(a) => cmd::bridge::publish(&a).map(success),
        Command::Suits(a) => cmd::bridge::suits(&a).map(|_| ExitCode::SUCCESS),
        Command::Rollback(a) => cmd::bridge::rollback(&a).map(success),
        Command::Suit(a) => cmd::suit::run(&a).map(success),
        Command::Bridge(c) => cmd::bridge::bridge(&c).map(|_| ExitCode::SUCCESS),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", message(&e));
            ExitCode::FAILURE
        }
    }
}
