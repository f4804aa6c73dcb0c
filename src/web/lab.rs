//! The live lab: the true plant under the current controller, stepped by the page's render
//! loop, with the history the plots draw and the model's own forecast.

use crate::closed_loop::Controller;
use crate::fit::FitMethod;
use crate::metrics::eigenvalues;
use crate::model::Model;
use crate::plant::{contact, step, tip_x, Integrator, Params, Scenario, State, DT};
use crate::render::scene::{self, SceneState};
use crate::rng::IcGenerator;
use super::law::LiveLaw;
pub use super::law::PLAN_STRIDE;
use nalgebra::DMatrix;
use serde_json::json;
use std::collections::VecDeque;
use wasm_bindgen::prelude::*;

/// Samples kept for the plots (10 s).
const HISTORY: usize = 1000;
/// Tip positions in the trail (1.5 s).
const TRAIL: usize = 150;
/// Values per history sample: t, x, θ, ẋ, θ̇, F, u, J, wall force.
pub const STRIDE: usize = 9;

/// Complex numbers as [re, im] pairs.
fn pairs(ev: &[nalgebra::Complex<f64>]) -> Vec<[f64; 2]> {
    ev.iter().map(|c| [c.re, c.im]).collect()
}

/// The live lab: true plant, controller, history for the plots.
#[wasm_bindgen]
pub struct Lab {
    scenario: Scenario,
    params: Params,
    z: State,
    u: f64,
    steps: u64,
    cost: f64,
    model: Option<Model>,
    ctrl: Option<Controller>,
    a: Option<DMatrix<f64>>,
    psi: Vec<f64>,
    history: VecDeque<[f64; STRIDE]>,
    trail: VecDeque<[f32; 2]>,
    diverged_at: Option<f64>,
    /// What left which bound when the run diverged.
    diverged_why: String,
    drag: Option<f64>,
    seed: u32,
    /// Times (s) at which a new controller took over, within the history: the plots mark them.
    changes: VecDeque<f64>,
    /// The control law: the LQR, clipped or not, or the constrained MPC (docs/method.md §16).
    law: LiveLaw,
}

/// Bounds past which a run counts as diverged: far beyond anything the plant does physically
/// (the walls stand at ±0.2 m), so only a run that is lost trips them.
const X_MAX: f64 = 1e4;
const THETA_MAX: f64 = 1e4;
const F_MAX: f64 = 1e9;

fn finite_state(z: &State) -> bool {
    divergence(z, 0.0).is_none()
}

/// Why a state (and the command that led to it) counts as diverged, naming the quantity and
/// the bound it left; `None` while it is within bounds.
fn divergence(z: &State, u: f64) -> Option<String> {
    if !u.is_finite() {
        return Some(format!("the command u became {u} (not finite)"));
    }
    const NAMES: [(&str, &str); 5] = [("x", "m"), ("θ", "rad"), ("ẋ", "m/s"), ("θ̇", "rad/s"), ("F", "N")];
    if let Some(i) = z.iter().position(|v| !v.is_finite()) {
        return Some(format!("{} became {} (not finite)", NAMES[i].0, z[i]));
    }
    [(0, X_MAX), (1, THETA_MAX), (4, F_MAX)]
        .into_iter()
        .find(|&(i, max)| z[i].abs() >= max)
        .map(|(i, max)| {
            let (name, unit) = NAMES[i];
            format!("{name} = {:.4e} {unit} left the bound |{name}| < {max:e} {unit}", z[i])
        })
}

#[wasm_bindgen]
impl Lab {
    /// A lab on a scenario ("canonical", "walls", "walls-spring") with plant time constant T.
    #[wasm_bindgen(constructor)]
    pub fn new(scenario: &str, tau: f64) -> Result<Lab, JsError> {
        let scenario: Scenario = scenario.parse().map_err(|e: String| JsError::new(&e))?;
        let tau = if tau.is_finite() && tau > DT { tau } else { 2.0 };
        let mut lab = Lab {
            scenario,
            params: Params::scenario(scenario, tau),
            z: [0.0; 5],
            u: 0.0,
            steps: 0,
            cost: 0.0,
            model: None,
            ctrl: None,
            a: None,
            psi: Vec::new(),
            history: VecDeque::with_capacity(HISTORY),
            trail: VecDeque::with_capacity(TRAIL),
            diverged_at: None,
            diverged_why: String::new(),
            drag: None,
            seed: 0,
            changes: VecDeque::new(),
            law: LiveLaw::new(),
        };
        lab.reset(0);
        Ok(lab)
    }

    /// Resets to the scenario's initial state for `seed` (the authors' rng(seed) generator).
    pub fn reset(&mut self, seed: u32) {
        self.seed = seed;
        self.z = IcGenerator::for_scenario(self.scenario).generate(seed);
        self.steps = 0;
        self.cost = 0.0;
        self.u = 0.0;
        self.diverged_at = None;
        self.history.clear();
        self.trail.clear();
        self.changes.clear();
        self.law.restart();
        self.record();
    }

    /// Changes the plant's scenario (keeps the state; the walls appear or vanish).
    pub fn set_scenario(&mut self, scenario: &str) -> Result<(), JsError> {
        let s: Scenario = scenario.parse().map_err(|e: String| JsError::new(&e))?;
        self.scenario = s;
        self.params = Params::scenario(s, self.params.tau);
        Ok(())
    }

    pub fn scenario(&self) -> String {
        self.scenario.name().into()
    }

    /// Loads a model (the project's or the authors' JSON) as the controller; the plant's T
    /// follows the model's. On error the previous controller stays and the message says why.
    pub fn set_model_json(&mut self, text: &str) -> Result<(), JsError> {
        let model = Model::from_json(text).map_err(|e| JsError::new(&e.0))?;
        if !model.k.iter().all(|v| v.is_finite()) {
            return Err(JsError::new("the model's gain K is not finite"));
        }
        let ctrl = Controller::from_model(&model);
        self.params = Params::scenario(self.scenario, model.tau);
        self.psi = vec![0.0; model.lifted_dim()];
        self.a = Some(model.a_matrix());
        self.ctrl = Some(ctrl);
        self.law.rebuild(Some(&model));
        self.model = Some(model);
        self.controller_changed();
        Ok(())
    }

    /// A new controller (model or law) takes over now: the plots mark it, and the running cost
    /// J, the new controller's own, starts again at 0.
    fn controller_changed(&mut self) {
        self.cost = 0.0;
        let t = self.t();
        let t0 = self.history.front().map_or(t, |h| h[0]);
        while self.changes.front().is_some_and(|&c| c < t0) {
            self.changes.pop_front();
        }
        if self.changes.back() != Some(&t) {
            self.changes.push_back(t);
        }
        // A sample at the change with J = 0, so that J restarts there in the plots and state().
        if !self.history.is_empty() {
            self.record();
        }
    }

    pub fn has_model(&self) -> bool {
        self.ctrl.is_some()
    }

    /// The current model as the project's JSON (empty string if none).
    pub fn model_json(&self) -> String {
        self.model.as_ref().map(|m| m.to_json()).unwrap_or_default()
    }

    /// Sets the control law (docs/method.md §16): `kind` "lqr" (clipped to ±u_max when u_max is
    /// a number > 0) or "mpc" with `horizon` samples (0: the default, 30) and the bounds u_max
    /// and F_max (Infinity, NaN or 0: no bound). Err names the setting that is not allowed; the
    /// running law stays. A model whose MPC cannot be built keeps running the LQR (clipped to
    /// u_max) and [`Lab::control_status`] says why.
    pub fn set_control(&mut self, kind: &str, horizon: u32, u_max: f64, f_max: f64) -> Result<(), JsError> {
        let law = LiveLaw::parse(kind, horizon, u_max, f_max).map_err(|e| JsError::new(&e))?;
        if law != self.law.law() {
            self.law.set(law, self.model.as_ref());
            if self.model.is_some() {
                self.controller_changed();
            }
        }
        Ok(())
    }

    /// The control law and, for the MPC, its counts and step times since the last reset, as
    /// JSON (see [`LiveLaw::status_json`]).
    pub fn control_status(&self) -> String {
        self.law.status_json()
    }

    /// The MPC's last plan with the model's prediction and the plant's run along it, flattened
    /// with [`PLAN_STRIDE`] values a step (u, model x, θ, F, plant x, θ, F); empty without one.
    pub fn plan(&self) -> Vec<f64> {
        self.law.plan(&self.params)
    }

    /// T, M, ε, method, source and the eigenvalues of A (split as the paper's Fig. 7: pre-filter
    /// pole A(5,5), the observable block A(6:,6:), the rest) and of A − BK, as JSON.
    pub fn model_info(&self) -> String {
        let Some(m) = &self.model else {
            return "null".into();
        };
        let a = m.a_matrix();
        let n = a.nrows();
        let b = m.b_matrix();
        let k = m.k_row();
        let acl = &a - &b * &k;
        let rbf = if n > 5 {
            eigenvalues(&a.view((5, 5), (n - 5, n - 5)).into_owned())
        } else {
            vec![]
        };
        let rest = eigenvalues(&a.view((0, 0), (4, 4)).into_owned());
        json!({
            "tau": m.tau,
            "m": m.m(),
            "epsilon": m.epsilon,
            "method": match m.method { FitMethod::Cck => "cck", FitMethod::Dmdc => "dmdc" },
            "scenario": m.scenario.map(|s| s.name()),
            "source": m.source,
            "prefilter": [a[(4, 4)], 0.0],
            "rbf": pairs(&rbf),
            "rest": pairs(&rest),
            "eig_a": pairs(&eigenvalues(&a)),
            "eig_cl": pairs(&eigenvalues(&acl)),
            "k_max": m.k.iter().fold(0.0f64, |acc, v| acc.max(v.abs())),
            "scaled": !m.state_scale.is_empty(),
        })
        .to_string()
    }

    /// Advances the simulation by `n` steps of Δt (at most 2000 a call). Returns whether the run
    /// is still finite.
    pub fn advance(&mut self, n: u32) -> bool {
        for _ in 0..n.min(2000) {
            if self.diverged_at.is_some() {
                return false;
            }
            self.step_once();
        }
        self.diverged_at.is_none()
    }

    fn step_once(&mut self) {
        let u = match &self.ctrl {
            Some(c) => {
                let u = self.law.command(c, &self.z, &mut self.psi);
                let m = self.model.as_ref().unwrap();
                let qcost: f64 = m
                    .q_diag
                    .iter()
                    .zip(&self.psi)
                    .map(|(q, p)| q * p * p)
                    .sum();
                self.cost += qcost + m.r * u * u;
                u
            }
            None => 0.0,
        };
        self.u = u;
        let mut z = step(&self.params, &self.z, u, DT, Integrator::Euler);
        if let Some(target) = self.drag {
            // The hand holds the cart: it moves toward the pointer, the pole keeps its dynamics.
            let v = ((target - self.z[0]) / 0.08).clamp(-4.0, 4.0);
            z[2] = v;
            z[0] = self.z[0] + v * DT;
        }
        self.steps += 1;
        if let Some(why) = divergence(&z, u) {
            self.diverged_at = Some(self.t());
            self.diverged_why = why;
            return;
        }
        self.z = z;
        self.record();
    }

    fn record(&mut self) {
        let c = contact(&self.params, &self.z);
        let [x, th, xd, thd, f] = self.z;
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history
            .push_back([self.t(), x, th, xd, thd, f, self.u, self.cost, c.left - c.right]);
        let tip = scene::tip(&self.params, x, scene::drawn_theta(&self.params, th));
        if self.trail.len() == TRAIL {
            self.trail.pop_front();
        }
        self.trail.push_back([tip.x, tip.y]);
    }

    /// Simulated time (s).
    pub fn t(&self) -> f64 {
        crate::plant::time(self.steps as usize, DT)
    }

    /// [t, x, θ, ẋ, θ̇, F, u, J, wall force] now.
    pub fn state(&self) -> Vec<f64> {
        self.history.back().map(|h| h.to_vec()).unwrap_or_default()
    }

    /// The last 10 s, flattened with [`STRIDE`] values a sample.
    pub fn history(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.history.len() * STRIDE);
        for h in &self.history {
            v.extend_from_slice(h);
        }
        v
    }

    /// Times (s) at which a new controller took over since the reset, within the last 10 s of
    /// history (the running cost J restarts at each).
    pub fn controller_changes(&self) -> Vec<f64> {
        let t0 = self.history.front().map_or(0.0, |h| h[0]);
        self.changes.iter().copied().filter(|&c| c >= t0).collect()
    }

    /// Time at which the run diverged, or NaN while it is finite.
    pub fn diverged_at(&self) -> f64 {
        self.diverged_at.unwrap_or(f64::NAN)
    }

    /// Why the run diverged ("x = 1.0001e4 m left the bound |x| < 1e4 m", "θ̇ became NaN (not
    /// finite)", …); empty while it is finite.
    pub fn divergence(&self) -> String {
        if self.diverged_at.is_some() {
            self.diverged_why.clone()
        } else {
            String::new()
        }
    }

    /// Sets the state (x, θ, ẋ, θ̇, F); rejected if not finite.
    pub fn set_state(&mut self, z: &[f64]) -> Result<(), JsError> {
        if z.len() != 5 || !z.iter().all(|v| v.is_finite()) {
            return Err(JsError::new("the state must be 5 finite numbers (x, θ, ẋ, θ̇, F)"));
        }
        self.z.copy_from_slice(z);
        self.diverged_at = None;
        self.record();
        Ok(())
    }

    /// Starts or moves a drag of the cart toward world x (m); NaN ends it.
    pub fn drag_to(&mut self, x: f64) {
        self.drag = if x.is_finite() {
            Some(x.clamp(-20.0, 20.0))
        } else {
            None
        };
    }

    pub fn dragging(&self) -> bool {
        self.drag.is_some()
    }

    /// A kick: adds `dv` (m/s) to the cart velocity and `dw` (rad/s) to the pole's.
    pub fn kick(&mut self, dv: f64, dw: f64) {
        if dv.is_finite() && dw.is_finite() && self.diverged_at.is_none() {
            self.z[2] += dv;
            self.z[3] += dw;
        }
    }

    /// Tip x (m) of the current state.
    pub fn tip_x(&self) -> f64 {
        tip_x(&self.params, &self.z)
    }

    /// The model's own closed-loop forecast of the next `steps` samples from ψ(z_now)
    /// (ψ⁺ = Aψ + Bu, u = −Kψ), then the true plant's run under the same controller from the
    /// same state: 2·steps·5 values (model first), NaN where a run left the finite range.
    pub fn predict(&self, steps: u32) -> Vec<f64> {
        let steps = steps.min(1000) as usize;
        let mut out = vec![f64::NAN; 2 * steps * 5];
        let (Some(m), Some(a), Some(ctrl)) = (&self.model, &self.a, &self.ctrl) else {
            return out;
        };
        let n = m.lifted_dim();
        let mut psi = vec![0.0; n];
        ctrl.observables.lift_into(&self.z, &mut psi);
        let mut next = vec![0.0; n];
        for k in 0..steps {
            let u: f64 = -m.k.iter().zip(&psi).map(|(k, p)| k * p).sum::<f64>();
            for i in 0..n {
                let mut s = m.b[i] * u;
                for j in 0..n {
                    s += a[(i, j)] * psi[j];
                }
                next[i] = s;
            }
            std::mem::swap(&mut psi, &mut next);
            if !psi.iter().all(|v| v.is_finite() && v.abs() < 1e6) {
                break;
            }
            out[k * 5..k * 5 + 5].copy_from_slice(&psi[..5]);
        }
        let mut z = self.z;
        let mut scratch = vec![0.0; n];
        let base = steps * 5;
        for k in 0..steps {
            let u = ctrl.command(&z, &mut scratch);
            z = step(&self.params, &z, u, DT, Integrator::Euler);
            if !finite_state(&z) {
                break;
            }
            out[base + k * 5..base + k * 5 + 5].copy_from_slice(&z);
        }
        out
    }
}

impl Lab {
    /// What the renderer draws now.
    pub(super) fn scene_state(&self) -> SceneState {
        SceneState {
            params: self.params,
            x: self.z[0],
            theta: self.z[1],
            f: self.z[4],
            u: self.u,
            contact: contact(&self.params, &self.z),
            trail: self.trail.iter().copied().collect(),
            dragging: self.drag.is_some(),
            diverged: self.diverged_at.is_some(),
        }
    }

    /// Cart x (m), for the renderer's hit rectangle.
    pub(super) fn cart_x(&self) -> f64 {
        self.z[0]
    }
}
