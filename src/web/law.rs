//! The lab's control law (docs/method.md §16): the paper's LQR, the clipped LQR or the
//! constrained Koopman MPC, as the page selects it, with what the page shows of the MPC: its
//! plan, the model's prediction along it, its step counts and step times.
//!
//! The commands are the core's: [`ClippedLqr`] and [`Mpc::step`] after the same lift, as
//! `cck simulate --controller …` runs them, so a run in the page gives the CLI's numbers
//! (tests/e2e/cli-wasm.mjs checks it).

use crate::closed_loop::{ClippedLqr, Controller, Policy};
use crate::model::Model;
use crate::mpc::{Condensed, ControlLaw, Mpc, MpcSettings, MpcStats, StepKind, DEFAULT_HORIZON, F_INDEX};
use crate::plant::{step, Integrator, Params, State, DT};
use serde_json::json;
use std::collections::VecDeque;

/// Values a step of [`LiveLaw::plan`]: u, the model's x, θ, F, the plant's x, θ, F.
pub const PLAN_STRIDE: usize = 7;

/// Step times kept for the status's median and maximum (10 s of steps).
const RECENT: usize = 1000;

/// Milliseconds from the global `performance.now()` (window, worker or Node); 0 where there is
/// none. The core keeps no clock (src/mpc/mod.rs).
fn now_ms() -> f64 {
    let perf = js_sys::Reflect::get(&js_sys::global(), &"performance".into()).ok();
    perf.and_then(|p| {
        let now = js_sys::Reflect::get(&p, &"now".into()).ok()?;
        let f: &js_sys::Function = wasm_bindgen::JsCast::dyn_ref(&now)?;
        f.call0(&p).ok()?.as_f64()
    })
    .unwrap_or(0.0)
}

/// The running law and the MPC it needs (built for the current model).
pub struct LiveLaw {
    law: ControlLaw,
    mpc: Option<Mpc>,
    /// Why the MPC could not be built for the current model ("" when it runs or is not asked
    /// for); meanwhile the LQR runs, clipped to u_max when one is set.
    error: String,
    stats: MpcStats,
    recent: VecDeque<f64>,
    last_ms: f64,
    last_kind: Option<StepKind>,
    last_slack: f64,
    /// ψ at the start of the last plan (its z₀), and the plant state it was lifted from.
    plan_psi: Vec<f64>,
    plan_z: State,
}

impl Default for LiveLaw {
    fn default() -> Self {
        LiveLaw::new()
    }
}

impl LiveLaw {
    pub fn new() -> LiveLaw {
        LiveLaw {
            law: ControlLaw::Lqr,
            mpc: None,
            error: String::new(),
            stats: MpcStats::default(),
            recent: VecDeque::with_capacity(RECENT),
            last_ms: 0.0,
            last_kind: None,
            last_slack: 0.0,
            plan_psi: Vec::new(),
            plan_z: [0.0; 5],
        }
    }

    pub fn law(&self) -> ControlLaw {
        self.law
    }

    /// The law the page asks for: `kind` "lqr" or "mpc"; a bound that is not a finite positive
    /// number (the page sends Infinity for "none") means no bound. Err: the settings are not
    /// allowed (the message names the setting); the running law stays.
    pub fn parse(kind: &str, horizon: u32, u_max: f64, f_max: f64) -> Result<ControlLaw, String> {
        let bound = |v: f64| (v.is_finite() && v > 0.0).then_some(v);
        let law = match kind {
            "lqr" => {
                if bound(f_max).is_some() {
                    return Err("a force bound F_max needs the MPC: the LQR cannot bound F".into());
                }
                match bound(u_max) {
                    Some(u_max) => ControlLaw::ClippedLqr { u_max },
                    None => ControlLaw::Lqr,
                }
            }
            "mpc" => {
                let horizon = if horizon == 0 { DEFAULT_HORIZON } else { horizon as usize };
                ControlLaw::Mpc(MpcSettings { horizon, u_max: bound(u_max), f_max: bound(f_max) })
            }
            other => return Err(format!("'{other}' is not a controller: use lqr or mpc")),
        };
        law.validate().map_err(|e| e.to_string())?;
        Ok(law)
    }

    /// Runs `law` from now on, its MPC built for `model` (if loaded). The counts restart.
    pub fn set(&mut self, law: ControlLaw, model: Option<&Model>) {
        self.law = law;
        self.rebuild(model);
    }

    /// Builds the MPC again for a new model (the condensed QP depends on A, B, Q, R and P).
    pub fn rebuild(&mut self, model: Option<&Model>) {
        self.mpc = None;
        self.error.clear();
        if let (ControlLaw::Mpc(s), Some(m)) = (self.law, model) {
            match Condensed::new(m, s) {
                Ok(c) => self.mpc = Some(Mpc::new(c)),
                Err(e) => self.error = e.to_string(),
            }
        }
        self.restart();
    }

    /// Clears the counts and times (a reset, a new law, a new model).
    pub fn restart(&mut self) {
        self.stats = MpcStats::default();
        self.recent.clear();
        self.last_ms = 0.0;
        self.last_kind = None;
        self.last_slack = 0.0;
        self.plan_psi.clear();
    }

    /// The command for state `z` (ψ(z) written into `psi`), timed and counted for the MPC.
    pub fn command(&mut self, lqr: &Controller, z: &State, psi: &mut [f64]) -> f64 {
        match (self.law, &mut self.mpc) {
            (ControlLaw::Lqr, _) => lqr.command(z, psi),
            (ControlLaw::ClippedLqr { u_max }, _) => ClippedLqr { lqr, u_max }.command(z, psi),
            (ControlLaw::Mpc(_), Some(mpc)) => {
                lqr.observables.lift_into(z, psi);
                let t0 = now_ms();
                let step = mpc.step(psi);
                let ms = now_ms() - t0;
                self.stats.add(step.kind, step.slack, ms);
                if self.recent.len() == RECENT {
                    self.recent.pop_front();
                }
                self.recent.push_back(ms);
                self.last_ms = ms;
                self.last_kind = Some(step.kind);
                self.last_slack = step.slack;
                self.plan_psi.clear();
                self.plan_psi.extend_from_slice(psi);
                self.plan_z = *z;
                step.u
            }
            // No MPC for this model (the status says why): the LQR, clipped where a u bound is set.
            (ControlLaw::Mpc(s), None) => match s.u_max {
                Some(u_max) => ClippedLqr { lqr, u_max }.command(z, psi),
                None => lqr.command(z, psi),
            },
        }
    }

    /// The last plan, the model's prediction along it and the true plant's run under it (open
    /// loop, from the state the plan was made at): for k = 0 … H − 1, the planned u_k, the
    /// model's x, θ, F of z_{k+1} and the plant's ([`PLAN_STRIDE`] values a step; NaN where the
    /// plant's run left the finite range); empty without a plan.
    pub fn plan(&self, params: &Params) -> Vec<f64> {
        let Some(mpc) = &self.mpc else { return Vec::new() };
        if self.plan_psi.is_empty() {
            return Vec::new();
        }
        let plan = mpc.plan();
        let z = mpc.condensed().predict(&self.plan_psi, plan);
        let mut out = Vec::with_capacity(plan.len() * PLAN_STRIDE);
        let mut plant = Some(self.plan_z);
        for (k, &u) in plan.iter().enumerate() {
            let zk = &z[k + 1];
            plant = plant.map(|p| step(params, &p, u, DT, Integrator::Euler)).filter(|p| p.iter().all(|v| v.is_finite() && v.abs() < 1e6));
            let [px, pth, _, _, pf] = plant.unwrap_or([f64::NAN; 5]);
            out.extend_from_slice(&[u, zk[0], zk[1], zk[F_INDEX], px, pth, pf]);
        }
        out
    }

    /// What the page's status shows, as JSON: the law, its bounds, whether the MPC runs (and
    /// why not), its counts since the last restart and its step times (ms) over the last 10 s.
    pub fn status_json(&self) -> String {
        let mut recent: Vec<f64> = self.recent.iter().copied().collect();
        recent.sort_by(f64::total_cmp);
        let median = (!recent.is_empty()).then(|| recent[recent.len() / 2]);
        let max = recent.last().copied();
        let kind = self.last_kind.map(|k| serde_json::to_value(k).expect("a step kind serialises"));
        json!({
            "controller": self.law.name(),
            "clipped": matches!(self.law, ControlLaw::ClippedLqr { .. }),
            "horizon": self.law.horizon(),
            "u_max": self.law.u_max(),
            "f_max": self.law.f_max(),
            "running": matches!(self.law, ControlLaw::Mpc(_)) && self.mpc.is_some(),
            "error": self.error,
            "steps": self.stats.steps,
            "qp_steps": self.stats.qp_steps,
            "infeasible_steps": self.stats.infeasible_steps,
            "failed_steps": self.stats.failed_steps,
            "max_slack": self.stats.max_slack,
            "solve_ms_last": self.last_ms,
            "solve_ms_p50": median,
            "solve_ms_max": max,
            "last_kind": kind,
            "last_slack": self.last_slack,
        })
        .to_string()
    }
}
