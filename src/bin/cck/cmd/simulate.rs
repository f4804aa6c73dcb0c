//! `cck simulate`: one run of the true plant, open loop or closed with a model's gain, printed
//! as CSV while it runs.

use super::args::{parse_num, parse_state, parse_steps, PlantArgs};
use super::io::{check_model_tau, read_model};
use cck_lab::closed_loop::open_loop_each;
use cck_lab::pipeline::native_clock;
use cck_lab::plant::{time, State, DT};
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// The flags of `cck simulate`: the plant, the run, and what drives it.
#[derive(Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    plant: PlantArgs,
    /// Initial state x,theta,xdot,thetadot,F (negative values as typed: --x0 -0.1,0.2,0,0,0).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_state)]
    x0: State,
    /// Number of samples N (rows printed).
    #[arg(long, value_parser = parse_steps)]
    steps: usize,
    /// Open-loop command: zero, or sine:AMP:FREQ_HZ (u_k = AMP·sin(2π·FREQ·t_k)). Ignored with --model.
    #[arg(long, default_value = "zero", allow_hyphen_values = true, value_parser = parse_input)]
    input: Input,
    /// Close the loop with this model's gain (K, or K_stored in the authors' files).
    #[arg(long)]
    model: Option<PathBuf>,
    #[command(flatten)]
    control: crate::control::ControlArgs,
}

#[derive(Clone, Copy)]
enum Input {
    Zero,
    Sine { amp: f64, freq: f64 },
}

fn parse_input(s: &str) -> Result<Input, String> {
    if s == "zero" {
        return Ok(Input::Zero);
    }
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() == 3 && parts[0] == "sine" {
        return Ok(Input::Sine { amp: parse_num(parts[1])?, freq: parse_num(parts[2])? });
    }
    Err(format!("'{s}' is not allowed; use zero or sine:AMP:FREQ_HZ (e.g. sine:5:0.5)"))
}

/// Writes a row to stdout; a closed pipe (`cck simulate … | head`) ends the process quietly.
fn write_row(w: &mut impl Write, row: std::fmt::Arguments) {
    if let Err(e) = w.write_fmt(row) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing output: {e}");
        std::process::exit(1);
    }
}

/// Prints the run as it is simulated (CSV, one row a sample), never holding it: a run of 10⁸
/// samples needs no more memory than one of 10.
pub fn run(a: SimulateArgs) -> Result<(), String> {
    let cfg = a.plant.sim_config(a.steps)?;
    crate::control::check_flags(&a.control, a.model.is_some())?;
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::new(stdout.lock());
    write_row(&mut w, format_args!("k,t,x,theta,xdot,thetadot,F,u\n"));
    // Rust's f64 Display is the shortest string that parses back to the same double.
    let mut row = |k: usize, z: &State, u: f64| {
        write_row(&mut w, format_args!("{k},{},{},{},{},{},{},{}\n", time(k, DT), z[0], z[1], z[2], z[3], z[4], u));
    };
    let diverged = match &a.model {
        Some(path) => {
            let model = read_model(path)?;
            check_model_tau(&model, a.plant.tau);
            let (end, stats) = crate::control::prepare(&a.control, &model)?.run_each(&cfg, a.x0, &native_clock(), &mut row);
            crate::control::report(stats.as_ref());
            end
        }
        None => match a.input {
            Input::Zero => open_loop_each(&cfg, a.x0, |_, _| 0.0, &mut row),
            Input::Sine { amp, freq } => open_loop_each(&cfg, a.x0, |_, t| amp * (2.0 * std::f64::consts::PI * freq * t).sin(), &mut row),
        },
    };
    // A diverged run's later rows are NaN, so that every run has N rows.
    if let Some(k) = diverged {
        for j in k..a.steps {
            row(j, &[f64::NAN; 5], f64::NAN);
        }
    }
    write_row(&mut w, format_args!(""));
    if let Err(e) = w.flush() {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            return Err(format!("writing output: {e}"));
        }
    }
    if let Some(k) = diverged {
        eprintln!("warning: the state became non-finite at sample {k} (t = {} s); later rows are NaN", time(k, DT));
    }
    Ok(())
}
