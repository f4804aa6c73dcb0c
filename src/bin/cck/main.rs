//! `cck`: the command-line face of the core — simulate, evaluate, fit, train, reproduce.
//! Output contract: see README.md ("The `cck` CLI"). Data go to stdout, messages to stderr;
//! a bad flag exits with status 2 and a message that names it and what is allowed.
//!
//! This file is the dispatch: each command's flags and handler are in `cmd/` (`reproduce/` for
//! `cck reproduce`, one file per figure or table).

mod budget;
mod control;
mod cmd;
mod plot;
mod reference;
mod reproduce;
mod shards;

use clap::{Args, Parser, Subcommand};
use cmd::evaluate::EvaluateArgs;
use cmd::fit::FitArgs;
use cmd::io::Failure;
use cmd::search::SearchArgs;
use cmd::simulate::SimulateArgs;
use cmd::train::TrainArgs;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "cck", version, about = "Actuator pre-filtering for Control-Coherent Koopman (CCK) LQR: \
simulate the cart-pole with compliant walls, train and evaluate Koopman LQR controllers, reproduce the paper")]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Memory the command may use (e.g. 4G, 500M, 2GiB); by default the smaller of physical
    /// memory and the address-space limit (ulimit -v). A setting that needs more is refused
    /// before anything is allocated.
    #[arg(long, global = true, value_name = "SIZE", value_parser = budget::parse_size)]
    max_memory: Option<u64>,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate the true plant; prints CSV `k,t,x,theta,xdot,thetadot,F,u` (N rows).
    Simulate(SimulateArgs),
    /// Closed-loop trial batch by seed; prints the paper's metrics as JSON.
    Evaluate(EvaluateArgs),
    /// Fit A (and B for DMDc) on a pairs CSV with the centres of a model; prints the model JSON.
    Fit(FitArgs),
    /// The whole pipeline: data, k-means++ centres, fit, DARE; writes a model file.
    Train(TrainArgs),
    /// Regenerate the paper's figures (4–9) and the §IV.B table from the authors' models.
    Reproduce(ReproduceArgs),
    /// Grid search over T, M, ε and seeds, scored with the authors' loss and the paper's
    /// metrics; one JSON line per grid point. `cck search merge` combines shards.
    Search(SearchArgs),
}

#[derive(Args)]
struct ReproduceArgs {
    /// Output folder (created): figures as SVG + CSV, the §IV.B table, summary.md.
    #[arg(long)]
    out: PathBuf,
    /// Folder of the authors' model files (JSON) to use instead of the copies built into cck.
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
}

/// Negative numbers are values, not flags, in every subcommand: `--ridge -1` gets "must be
/// ≥ 0" rather than "unexpected argument '-1'".
fn allow_negative(cmd: clap::Command) -> clap::Command {
    cmd.allow_negative_numbers(true).mut_subcommands(allow_negative)
}

fn main() -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    cck_lab::par::keep_freed_memory();
    cck_lab::par::join_pool();
    let matches = allow_negative(Cli::command()).get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    cck_lab::memory::set_budget(budget::of_process(cli.max_memory));
    let r: Result<(), Failure> = match cli.command {
        Command::Simulate(a) => cmd::simulate::run(a).map_err(Failure::from),
        Command::Evaluate(a) => cmd::evaluate::run(a),
        Command::Fit(a) => cmd::fit::run(a).map_err(Failure::from),
        Command::Train(a) => cmd::train::run(a).map_err(Failure::from),
        Command::Reproduce(a) => reproduce::run(&a.out, a.models.map_or(reference::Models::Embedded, reference::Models::Dir)).map_err(Failure::from),
        Command::Search(a) => cmd::search::run(a).map_err(Failure::from),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.message);
            ExitCode::from(e.code)
        }
    }
}
