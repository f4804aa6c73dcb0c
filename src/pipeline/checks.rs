//! Checks that turn a setting the data cannot support into a message naming the remedy.

use super::*;

/// Observables that are 0 on every sample (their exponential underflows: ε is too small for
/// the data), each with the smallest radial argument over the samples. Stops at the first
/// samples in the usual case, where every observable is positive somewhere.
pub fn vanishing_observables(obs: &Observables, pairs: &Pairs) -> Vec<(usize, f64)> {
    let m = obs.m();
    let mut seen = vec![false; m];
    let mut left = m;
    let mut psi = vec![0.0; obs.lifted_dim()];
    for z in &pairs.x_t {
        obs.lift_into(z, &mut psi);
        for (s, g) in seen.iter_mut().zip(&psi[crate::observables::N_STATE..]) {
            if !*s && *g != 0.0 {
                *s = true;
                left -= 1;
            }
        }
        if left == 0 {
            return Vec::new();
        }
    }
    (0..m)
        .filter(|&i| !seen[i])
        .map(|i| (i, pairs.x_t.iter().map(|z| obs.radial_arg(z, i)).fold(f64::INFINITY, f64::min)))
        .collect()
}

/// The named error or warning for observables that vanish on the data, with the remedy: the
/// smallest ε at which the nearest sample gives g = e^(−700) instead of an underflow.
pub(super) fn vanishing_message(cfg: &TrainConfig, obs: &Observables, vanish: &[(usize, f64)]) -> String {
    let need = vanish.iter().map(|&(_, r)| (r / 700.0).sqrt()).fold(0.0, f64::max);
    let which: Vec<String> = vanish.iter().take(8).map(|(i, _)| (i + 1).to_string()).collect();
    format!(
        "{} of the M = {} observables ({}{}) are 0 on all {} samples: ε = {} is so small that exp(−r/ε²) underflows          for every sample; use ε ≥ {:.3} (the paper uses 1.1 to 6) or fewer observables",
        vanish.len(),
        obs.m(),
        if vanish.len() == obs.m() { "all".to_string() } else { format!("number {}", which.join(", ")) },
        if vanish.len() > 8 { ", …" } else { "" },
        cfg.samples,
        short_num(cfg.dilation),
        need
    )
}

/// A number as a person would write it: plain in 1e-4 … 1e6, in exponent form outside.
pub fn short_num(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Whether a retrain of `cfg` fits in the memory budget ([`crate::memory::budget`]); the
/// message names the need, the budget and the largest N (or M) that fits.
pub fn check_memory(cfg: &TrainConfig) -> Result<(), String> {
    use crate::memory::{grouped, largest_fitting, retrain};
    let threads = crate::par::threads();
    let budget = crate::memory::budget();
    let need = retrain(cfg, threads);
    if need.bytes <= budget.bytes {
        return Ok(());
    }
    let what = format!("N = {} samples with M = {}", grouped(cfg.samples as u64), cfg.observables);
    let fewer_n = largest_fitting(&budget, cfg.observables + 5, cfg.samples, |n| retrain(&TrainConfig { samples: n, ..cfg.clone() }, threads).bytes);
    let fewer_m = largest_fitting(&budget, 1, cfg.observables, |m| retrain(&TrainConfig { observables: m, ..cfg.clone() }, threads).bytes);
    // Name the knob that helps: N where the samples dominate, M where the lifted dimension does.
    let by_n = fewer_n.filter(|&n| n * 2 >= cfg.samples / 1000 || fewer_m.is_none());
    let remedies = [
        by_n.map_or(String::new(), |n| format!("use at most N = {}", grouped(n as u64))),
        match (by_n, fewer_m) {
            (None, None) => "use fewer samples N and fewer observables M".into(),
            (_, Some(m)) if by_n.is_none() || need.per_sample == 0 => format!("use at most M = {m} observables"),
            _ => String::new(),
        },
        if cfg.kmeans_sample == 0 {
            if budget.cli { "cluster a subsample (--kmeans-sample)".into() } else { "cluster a subsample (k-means on the first … samples)".into() }
        } else {
            String::new()
        },
        if budget.cli { "--max-memory where more memory is free".into() } else { String::new() },
    ];
    crate::memory::check(&what, &need, &budget, &remedies)
}
