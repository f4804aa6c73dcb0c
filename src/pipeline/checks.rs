//! Checks that turn a setting the data cannot support into a message naming the remedy.

use crate::data::Pairs;
use crate::fit::FitMethod;
use crate::observables::Observables;
use super::config::TrainConfig;
use crate::memory::Need;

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
    use crate::memory::{grouped, largest_fitting};
    let threads = crate::par::threads();
    let budget = crate::memory::budget();
    let need = memory_need(cfg, threads);
    if need.bytes <= budget.bytes {
        return Ok(());
    }
    let what = format!("N = {} samples with M = {}", grouped(cfg.samples as u64), cfg.observables);
    let fewer_n = largest_fitting(&budget, cfg.observables + 5, cfg.samples, |n| memory_need(&TrainConfig { samples: n, ..cfg.clone() }, threads).bytes);
    let fewer_m = largest_fitting(&budget, 1, cfg.observables, |m| memory_need(&TrainConfig { observables: m, ..cfg.clone() }, threads).bytes);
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

/// The peak memory of one retrain ([`crate::pipeline::train`]) of `cfg` on `threads` threads.
/// The stages run one after another: the data stage holds the pairs; the centres stage the
/// pairs, the clustering copy and the k-means; the fit stage the pairs, the streams in flight
/// and the model; the DARE its matrices. The largest of these is the peak.
pub fn memory_need(cfg: &TrainConfig, threads: usize) -> Need {
    let rows = crate::data::rows(cfg.samples, cfg.method == FitMethod::Dmdc) as u64;
    let pairs = crate::data::bytes(rows);
    let clustered = if cfg.kmeans_sample > 0 { (cfg.kmeans_sample as u64).min(rows) } else { rows };
    let d = 5 - usize::from(cfg.nox);
    let k = cfg.observables as u64;
    // The rows are clustered in place unless a coordinate is dropped or scaled (`pipeline::centers`).
    let copy = if cfg.nox || cfg.scale_states { clustered * d as u64 * 8 } else { 0 };
    let kmeans = crate::kmeans::bytes(clustered, k, d as u64);
    let n = 5 + k;
    let with_u = cfg.method == FitMethod::Dmdc;
    let p = n - u64::from(cfg.nox) + u64::from(with_u);
    let q = n - u64::from(cfg.nox);
    let fit = crate::fit::bytes(p, q, threads as u64);
    let model = crate::model::bytes(n, k, d as u64);
    let lqr = crate::lqr::bytes(n);
    let stages = [
        ("training pairs", pairs),
        ("k-means", pairs.saturating_add(copy).saturating_add(kmeans)),
        ("fit", pairs.saturating_add(fit)),
        ("DARE", pairs.saturating_add(lqr).saturating_add(model)),
    ];
    // The small allocations of every stage (settings, messages, the thread pool's jobs).
    const SMALL: u64 = 64 << 10;
    let top = stages.iter().map(|s| s.1).max().unwrap_or(0);
    let peak = top + SMALL;
    let centres_peak = stages[1].1 == top;
    let mut parts = vec![("training pairs", pairs)];
    if centres_peak {
        parts.push(("k-means", copy.saturating_add(kmeans)));
    } else if stages[2].1 == top {
        parts.push(("the fit", fit));
    } else if stages[3].1 == top {
        parts.push(("the DARE and the model", lqr.saturating_add(model)));
    }
    // The marginal cost of one more sample (the k-means only where it clusters every sample).
    let per_row = crate::data::bytes(1) + if centres_peak && cfg.kmeans_sample == 0 { crate::kmeans::bytes_per_point() + if copy > 0 { d as u64 * 8 } else { 0 } } else { 0 };
    let per_sample = per_row * crate::data::rows(1, cfg.method == FitMethod::Dmdc) as u64;
    Need { bytes: peak, parts, per_sample }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::{check, largest_fitting, round_down, Budget};

    #[test]
    fn the_paper_setting_fits_and_a_huge_one_is_refused_with_the_largest_that_fits() {
        let cfg = TrainConfig::paper(crate::plant::Scenario::WallsSpring, 2.0, 9, 1.1, 50_000, 1);
        let need = memory_need(&cfg, 2);
        assert!(need.bytes > 50_000 * 88 && need.bytes < 20_000_000, "{need:?}");
        let budget = Budget { bytes: 4_000_000_000, source: "the address-space limit".into(), cli: true };
        assert!(check("N = 50 000 samples", &need, &budget, &[]).is_ok());
        let mut big = cfg.clone();
        big.samples = 2_000_000_000;
        let e = check("N = 2 000 000 000 samples", &memory_need(&big, 2), &budget, &["use fewer".into(), "".into(), "or that".into()]).unwrap_err();
        assert!(e.starts_with("N = 2 000 000 000 samples would need 291 GB (training pairs 176 GB, k-means 115 GB)"), "{e}");
        assert!(e.ends_with("the memory available is 4.0 GB (the address-space limit): use fewer, or or that"), "{e}");
        // The largest N that fits does, and one a little larger (past the rounding) does not.
        let at = |n: usize| memory_need(&TrainConfig { samples: n, ..cfg.clone() }, 2).bytes;
        let n = largest_fitting(&budget, 1, big.samples, at).unwrap();
        assert!(at(n) <= budget.bytes && at((n as f64 * 1.12) as usize) > budget.bytes, "{n}");
        assert_eq!(n, round_down(n as u64) as usize);
        assert_eq!(largest_fitting(&Budget { bytes: 10, ..budget }, 1, 10, at), None);
    }
}
