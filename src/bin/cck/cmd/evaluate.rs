//! `cck evaluate`: a closed-loop trial batch by seed, scored with the paper's metrics.

use super::args::{parse_count, parse_ics, parse_steps, PlantArgs};
use super::io::{bar, check_model_tau, emit, read_model, Failure};
use cck_lab::model::pretty_json;
use cck_lab::rng::IcGenerator;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;

/// The flags of `cck evaluate`: the model, the plant, and the batch.
#[derive(Args)]
pub struct EvaluateArgs {
    /// Model file (the project's or the authors' JSON).
    #[arg(long)]
    model: PathBuf,
    #[command(flatten)]
    plant: PlantArgs,
    /// Initial-condition generator: canonical, walls, walls-spring (F0 = r5), fig6 (F0 = r5 − ½).
    #[arg(long, value_parser = parse_ics)]
    ics: IcGenerator,
    /// First seed; trial i uses MATLAB rng(seed_from + i).
    #[arg(long, default_value_t = 0)]
    seed_from: u32,
    /// Number of trials.
    #[arg(long, value_parser = parse_count)]
    trials: usize,
    /// Samples per trial (1200 = 12 s, 600 = 6 s).
    #[arg(long, value_parser = parse_steps)]
    steps: usize,
    /// Also write one row per trial: seed,finite,lqr_cost,mse_full,mse_pos.
    #[arg(long)]
    per_trial: Option<PathBuf>,
    #[command(flatten)]
    control: crate::control::ControlArgs,
}

/// A trial batch in constant memory: the trials run in blocks, each block's rows go to
/// `--per-trial` as soon as it ends, and Ctrl-C stops after the block in hand, with the summary
/// of the trials run and their rows kept (exit status 130).
pub fn run(a: EvaluateArgs) -> Result<(), Failure> {
    let model = read_model(&a.model)?;
    let cfg = a.plant.sim_config(a.steps)?;
    check_model_tau(&model, a.plant.tau);
    let law = crate::control::prepare(&a.control, &model)?;
    let last = a.seed_from as u64 + a.trials as u64 - 1;
    if last > u32::MAX as u64 {
        return Err(format!("--seed-from {} with --trials {} exceeds the largest seed {}", a.seed_from, a.trials, u32::MAX).into());
    }
    let mut rows = match &a.per_trial {
        Some(path) => {
            let f = std::fs::File::create(path).map_err(|e| format!("cannot write --per-trial '{}': {e}", path.display()))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(w, "seed,finite,lqr_cost,mse_full,mse_pos").and_then(|()| w.flush()).map_err(|e| format!("writing --per-trial: {e}"))?;
            Some((w, path))
        }
        None => None,
    };
    let stop = interrupt_flag();
    let pb = bar(a.trials as u64, "trials");
    let mut failed = None;
    let clock = cck_lab::pipeline::native_clock();
    let (tally, stats) = cck_lab::evaluate::stream_law(&cfg, &model, &law, &clock, a.ics, a.seed_from, a.trials as u64, |block| {
        if let Some((w, path)) = rows.as_mut() {
            let wrote = block.iter().try_for_each(|(seed, m)| writeln!(w, "{seed},{},{},{},{}", u8::from(m.finite), m.lqr_cost, m.mse_full, m.mse_pos)).and_then(|()| w.flush());
            if let Err(e) = wrote {
                failed = Some(format!("cannot write --per-trial '{}': {e}", path.display()));
                return false;
            }
        }
        pb.inc(block.len() as u64);
        !stop.load(std::sync::atomic::Ordering::Relaxed)
    });
    pb.finish_and_clear();
    if let Some(e) = failed {
        return Err(e.into());
    }
    let interrupted = tally.trials < a.trials;
    let s = tally.summary();
    let mut v = serde_json::to_value(&s).unwrap();
    let o = v.as_object_mut().unwrap();
    o.insert("scenario".into(), a.plant.scenario.name().into());
    o.insert("tau".into(), a.plant.tau.into());
    o.insert("ics".into(), a.ics.name().into());
    o.insert("seed_from".into(), a.seed_from.into());
    o.insert("steps".into(), a.steps.into());
    o.insert("model".into(), a.model.display().to_string().into());
    o.extend(crate::control::json_fields(&law.law, stats.as_ref()).into_iter().map(|(k, v)| (k.to_owned(), v)));
    crate::control::report(stats.as_ref());
    if interrupted {
        o.insert("interrupted".into(), true.into());
        o.insert("trials_asked".into(), a.trials.into());
    }
    emit(&pretty_json(&v))?;
    if interrupted {
        let kept = a.per_trial.as_ref().map_or(String::new(), |p| format!("; their rows are in '{}'", p.display()));
        return Err(Failure { message: format!("interrupted after {} of {} trials: the summary above is theirs{kept}", tally.trials, a.trials), code: 130 });
    }
    Ok(())
}

/// Set when the user presses Ctrl-C (SIGINT), for a command that stops cleanly after the work
/// in hand instead of dying mid-write; a second Ctrl-C ends the process at once (exit 130,
/// with what was written so far). Without a handler (an error installing it), Ctrl-C ends the
/// process as usual.
fn interrupt_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::atomic::Ordering;
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let f = flag.clone();
    let _ = ctrlc::set_handler(move || {
        if f.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
        eprintln!("\nstopping after the trials in hand (Ctrl-C again to stop at once)…");
    });
    flag
}
