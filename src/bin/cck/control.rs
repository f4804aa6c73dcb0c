//! The controller flags of `cck simulate` and `cck evaluate` (docs/method.md §16): the paper's
//! LQR (clipped with `--u-max`) or the constrained MPC.

use cck_lab::mpc::ControlLaw;
use cck_lab::mpc::{MpcSettings, MpcStats, DEFAULT_HORIZON, MAX_HORIZON};
use clap::Args;

#[derive(Args, Clone, Debug)]
pub struct ControlArgs {
    /// Controller: lqr (the paper's u = −K·ψ; clipped to ±U with --u-max) or mpc (the constrained
    /// Koopman MPC; needs --model).
    #[arg(long, default_value = "lqr", value_parser = parse_controller)]
    pub controller: Kind,
    /// MPC horizon H in samples (1 to 200; default 30). mpc only.
    #[arg(long, value_parser = parse_horizon)]
    pub horizon: Option<usize>,
    /// Command bound |u| ≤ U in N (> 0): the MPC's input constraint, or the clip of the LQR.
    #[arg(long, value_name = "U", value_parser = parse_bound)]
    pub u_max: Option<f64>,
    /// Force bound |F| ≤ FM in N (> 0) on the filtered force, over the MPC's horizon. mpc only.
    #[arg(long, value_name = "FM", value_parser = parse_bound)]
    pub f_max: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Lqr,
    Mpc,
}

fn parse_controller(s: &str) -> Result<Kind, String> {
    match s {
        "lqr" => Ok(Kind::Lqr),
        "mpc" => Ok(Kind::Mpc),
        _ => Err(format!("'{s}' is not a controller; use lqr or mpc")),
    }
}

fn parse_horizon(s: &str) -> Result<usize, String> {
    let h: usize = s.trim().parse().map_err(|_| format!("'{s}' is not a whole number; the horizon must be from 1 to {MAX_HORIZON}"))?;
    if !(1..=MAX_HORIZON).contains(&h) {
        return Err(format!("{h} is not allowed: the horizon must be from 1 to {MAX_HORIZON} samples"));
    }
    Ok(h)
}

fn parse_bound(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number; a bound must be a finite number > 0"))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("{s} is not allowed: a bound must be a finite number > 0"));
    }
    Ok(v)
}

impl ControlArgs {
    /// The control law the flags ask for; flags that do not apply to the controller are refused.
    pub fn law(&self) -> Result<ControlLaw, String> {
        match self.controller {
            Kind::Lqr => {
                if self.f_max.is_some() {
                    return Err("--f-max is not allowed with --controller lqr: the LQR cannot bound the force; use --controller mpc".into());
                }
                if self.horizon.is_some() {
                    return Err("--horizon is not allowed with --controller lqr: the LQR has no horizon; use --controller mpc".into());
                }
                Ok(match self.u_max {
                    Some(u_max) => ControlLaw::ClippedLqr { u_max },
                    None => ControlLaw::Lqr,
                })
            }
            Kind::Mpc => Ok(ControlLaw::Mpc(MpcSettings { horizon: self.horizon.unwrap_or(DEFAULT_HORIZON), u_max: self.u_max, f_max: self.f_max })),
        }
    }
}

/// The fields `cck evaluate` adds to its JSON for the controller (null: no bound, no MPC).
pub fn json_fields(law: &ControlLaw, stats: Option<&MpcStats>) -> Vec<(&'static str, serde_json::Value)> {
    use serde_json::Value;
    let opt = |v: Option<f64>| v.map_or(Value::Null, Value::from);
    vec![
        ("controller", law.name().into()),
        ("horizon", law.horizon().map_or(Value::Null, Value::from)),
        ("u_max", opt(law.u_max())),
        ("f_max", opt(law.f_max())),
        ("infeasible_steps", stats.map_or(Value::from(0), |s| s.infeasible_steps.into())),
        ("mpc_qp_steps", stats.map_or(Value::Null, |s| s.qp_steps.into())),
        ("mpc_failed_steps", stats.map_or(Value::Null, |s| s.failed_steps.into())),
        ("mpc_solve_ms_p50", opt(stats.and_then(|s| s.times.median_ms()))),
        ("mpc_solve_ms_max", opt(stats.and_then(|s| s.times.max_ms()))),
    ]
}

/// A note on stderr when MPC steps had to soften the force bound or fell back.
pub fn report(stats: Option<&MpcStats>) {
    let Some(s) = stats else { return };
    if s.infeasible_steps > 0 {
        eprintln!(
            "note: {} of {} MPC steps could not meet every bound (the force bound was softened; largest excess {:.3e} N)",
            s.infeasible_steps, s.steps, s.max_slack
        );
    }
    if s.failed_steps > 0 {
        eprintln!("warning: the QP solver failed in {} of {} MPC steps; the clipped unconstrained plan was applied", s.failed_steps, s.steps);
    }
}

/// The law of the flags, made ready for `model` (the MPC's condensed QP built).
pub fn prepare(args: &ControlArgs, model: &cck_lab::model::Model) -> Result<cck_lab::evaluate::PreparedLaw, String> {
    let law = args.law()?;
    cck_lab::evaluate::PreparedLaw::new(model, law).map_err(|e| e.to_string())
}

/// Checks the flags before any output: each on its own, and that a closed loop is asked for
/// (`closed`, a --model given) when they need one.
pub fn check_flags(args: &ControlArgs, closed: bool) -> Result<(), String> {
    if args.law()? != ControlLaw::Lqr && !closed {
        return Err("--controller mpc and --u-max close the loop: they need --model".into());
    }
    Ok(())
}
