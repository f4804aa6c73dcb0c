//! Closed-loop simulation of the true nonlinear plant under the Koopman LQR, u = −K·ψ(z)
//! (docs/method.md §10), or another [`Policy`] (the clipped LQR here, the constrained MPC of §16 in
//! [`crate::mpc`]), and open-loop runs. A run is visited sample by sample
//! ([`closed_loop_each`], [`open_loop_each`]), so a caller that needs only its metrics or
//! prints it as it goes holds no trajectory; [`closed_loop`] and [`open_loop`] keep one.

use crate::model::Model;
use crate::observables::Observables;
use crate::plant::{step, Integrator, Params, State};

/// The controller u = −K·ψ(z): no saturation, no observer, no offset correction.
#[derive(Clone, Debug)]
pub struct Controller {
    pub observables: Observables,
    pub k: Vec<f64>,
}

impl Controller {
    pub fn from_model(model: &Model) -> Controller {
        Controller {
            observables: model.observables(),
            k: model.k.clone(),
        }
    }

    /// u = −K·ψ, with ψ written into `psi` (length 5 + M) for the caller's cost.
    #[inline(always)]
    pub fn command(&self, z: &State, psi: &mut [f64]) -> f64 {
        self.observables.lift_into(z, psi);
        // Sequential fused multiply-adds: the summation of the authors' Octave runs (it
        // reproduces their stored u bit for bit in 180 of 186 reference states).
        let mut s = 0.0f64;
        for (k, p) in self.k.iter().zip(psi.iter()) {
            s = k.mul_add(*p, s);
        }
        -s
    }
}

/// A feedback law the closed loop calls once a sample: u_k from z_k, with ψ(z_k) written into
/// `psi` (length 5 + M).
pub trait Policy {
    fn command(&mut self, z: &State, psi: &mut [f64]) -> f64;
    /// The lifted dimension 5 + M of `psi`.
    fn lifted_dim(&self) -> usize;
}

impl Policy for &Controller {
    #[inline(always)]
    fn command(&mut self, z: &State, psi: &mut [f64]) -> f64 {
        Controller::command(self, z, psi)
    }
    fn lifted_dim(&self) -> usize {
        self.observables.lifted_dim()
    }
}

/// The clipped LQR u = clip(−K·ψ, ±u_max) (docs/method.md §16): the baseline a practitioner
/// would use with a saturating actuator.
#[derive(Clone, Copy, Debug)]
pub struct ClippedLqr<'a> {
    pub lqr: &'a Controller,
    pub u_max: f64,
}

impl Policy for ClippedLqr<'_> {
    #[inline(always)]
    fn command(&mut self, z: &State, psi: &mut [f64]) -> f64 {
        self.lqr.command(z, psi).clamp(-self.u_max, self.u_max)
    }
    fn lifted_dim(&self) -> usize {
        self.lqr.observables.lifted_dim()
    }
}


/// Plant, integrator and horizon of a simulation.
#[derive(Clone, Copy, Debug)]
pub struct SimConfig {
    pub params: Params,
    pub integrator: Integrator,
    pub dt: f64,
    /// Number of samples N (t = 0, Δt, …, (N−1)·Δt).
    pub steps: usize,
}

/// A simulated run: N states, N commands (the last 0 in closed loop, as the authors stored it).
#[derive(Clone, Debug, Default)]
pub struct Trajectory {
    pub z: Vec<State>,
    pub u: Vec<f64>,
    /// First sample that is not finite, if the run diverged; later samples are NaN.
    pub diverged_at: Option<usize>,
}

impl Trajectory {
    pub fn finite(&self) -> bool {
        self.diverged_at.is_none()
    }

    /// The trajectory of `steps` samples that `run` visits (one of the `*_each` loops given a
    /// visitor; it returns the first sample that is not finite), NaN from there on.
    pub fn collect(steps: usize, run: impl FnOnce(&mut dyn FnMut(usize, &State, f64)) -> Option<usize>) -> Trajectory {
        let mut t = Trajectory { z: Vec::with_capacity(steps), u: Vec::with_capacity(steps), diverged_at: None };
        if let Some(k) = run(&mut |_, z, u| {
            t.z.push(*z);
            t.u.push(u);
        }) {
            t.diverge(k, steps);
        }
        t
    }

    /// Pads a diverged run with NaN from sample `k` on.
    fn diverge(&mut self, k: usize, steps: usize) {
        self.diverged_at = Some(k);
        self.z.truncate(k);
        self.u.truncate(k);
        self.z.resize(steps, [f64::NAN; 5]);
        self.u.resize(steps, f64::NAN);
    }
}

fn is_finite(z: &State) -> bool {
    z.iter().all(|v| v.is_finite())
}

/// Closed loop per docs/method.md §10: for k = 0 … N−2, ψ_k = ψ(z_k), u_k = −K·ψ_k, one plant step;
/// u_{N−1} = 0 (never computed). A non-finite state ends the run (counted as failed).
pub fn closed_loop(cfg: &SimConfig, ctrl: &Controller, z0: State) -> Trajectory {
    Trajectory::collect(cfg.steps, |visit| closed_loop_each(cfg, ctrl, z0, visit))
}

/// [`closed_loop`] without the trajectory: `visit(k, z_k, u_k)` for every sample until the state
/// is no longer finite; returns the first sample that is not (None for a finite run).
pub fn closed_loop_each(cfg: &SimConfig, ctrl: &Controller, z0: State, visit: impl FnMut(usize, &State, f64)) -> Option<usize> {
    policy_loop_each(cfg, &mut { ctrl }, z0, visit)
}

/// [`closed_loop`] under any [`Policy`], keeping the trajectory.
pub fn policy_loop(cfg: &SimConfig, policy: &mut impl Policy, z0: State) -> Trajectory {
    Trajectory::collect(cfg.steps, |visit| policy_loop_each(cfg, policy, z0, visit))
}

/// [`closed_loop_each`] under any [`Policy`]: the same loop, u_k = policy(z_k).
pub fn policy_loop_each<P: Policy>(cfg: &SimConfig, policy: &mut P, z0: State, mut visit: impl FnMut(usize, &State, f64)) -> Option<usize> {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA (checked just above).
        return unsafe { closed_loop_avx2(cfg, policy, z0, &mut visit) };
    }
    closed_loop_impl(cfg, policy, z0, &mut visit)
}

/// The same loop compiled for AVX2 + FMA: the lift's exp/sqrt passes run four wide and
/// `mul_add` is one instruction instead of a libm call. Same bits: `mul_add` is fused on every
/// path, and nothing else is contracted.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn closed_loop_avx2<P: Policy>(cfg: &SimConfig, policy: &mut P, z0: State, visit: &mut impl FnMut(usize, &State, f64)) -> Option<usize> {
    closed_loop_impl(cfg, policy, z0, visit)
}

#[inline(always)]
fn closed_loop_impl<P: Policy>(cfg: &SimConfig, ctrl: &mut P, z0: State, visit: &mut impl FnMut(usize, &State, f64)) -> Option<usize> {
    let n = cfg.steps;
    let mut psi = vec![0.0; ctrl.lifted_dim()];
    let mut z = z0;
    for k in 0..n {
        if !is_finite(&z) {
            return Some(k);
        }
        if k + 1 == n {
            visit(k, &z, 0.0);
            break;
        }
        let u = ctrl.command(&z, &mut psi);
        visit(k, &z, u);
        z = step(&cfg.params, &z, u, cfg.dt, cfg.integrator);
    }
    None
}

/// Open loop with a given command sequence u_k = input(k, t_k), applied at every sample.
pub fn open_loop(cfg: &SimConfig, z0: State, input: impl FnMut(usize, f64) -> f64) -> Trajectory {
    Trajectory::collect(cfg.steps, |visit| open_loop_each(cfg, z0, input, visit))
}

/// [`open_loop`] without the trajectory, as [`closed_loop_each`].
pub fn open_loop_each(cfg: &SimConfig, z0: State, mut input: impl FnMut(usize, f64) -> f64, mut visit: impl FnMut(usize, &State, f64)) -> Option<usize> {
    let mut z = z0;
    for k in 0..cfg.steps {
        if !is_finite(&z) {
            return Some(k);
        }
        let u = input(k, crate::plant::time(k, cfg.dt));
        visit(k, &z, u);
        z = step(&cfg.params, &z, u, cfg.dt, cfg.integrator);
    }
    None
}
