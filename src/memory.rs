//! Memory: what a retrain will hold, computed from its settings before anything is allocated,
//! and the budget it has to fit in.
//!
//! Every stage knows its own large buffers (`data::bytes`, `kmeans::bytes`, `fit::bytes`,
//! `lqr::bytes`); [`retrain`] adds them up the way the stages hold them (the training data
//! stay while the centres and the fit are computed; the k-means buffers are gone before the
//! fit). A setting whose need exceeds the [`Budget`] is refused with a message that names the
//! figure and the largest setting that fits, instead of aborting when an allocation fails. The
//! estimate is an upper bound of what the heap holds at its peak (`tests/memory.rs` measures
//! that with a counting allocator), and the large buffers are allocated fallibly as well, so a
//! wrong estimate still ends in the same message.

use crate::fit::FitMethod;
use crate::pipeline::TrainConfig;

/// How much memory a command may use, and what sets that limit (for messages).
#[derive(Clone, Debug, PartialEq)]
pub struct Budget {
    pub bytes: u64,
    /// "the address-space limit (ulimit -v)", "physical memory", "--max-memory", …
    pub source: String,
    /// The command line's remedies ("--kmeans-sample", "--max-memory") apply; the page has its
    /// own controls.
    pub cli: bool,
}

impl Budget {
    /// No limit (the default natively: the `cck` command sets its own).
    pub fn unlimited() -> Budget {
        Budget { bytes: u64::MAX, source: "no limit".into(), cli: false }
    }

    /// A wasm instance: 4 GB of linear memory at most (wasm32, 4 GiB, less a margin for the
    /// code, the stack and the worker's own data).
    pub fn wasm() -> Budget {
        Budget { bytes: 4_000_000_000 - 64_000_000, source: "a page's worker can hold 4 GB at most".into(), cli: false }
    }
}

static BUDGET: std::sync::Mutex<Option<Budget>> = std::sync::Mutex::new(None);

/// Sets the budget the pipeline checks every retrain against (the `cck` command: the machine's
/// memory, its address-space limit or `--max-memory`).
pub fn set_budget(budget: Budget) {
    *BUDGET.lock().unwrap_or_else(|e| e.into_inner()) = Some(budget);
}

/// The budget set with [`set_budget`]; otherwise unlimited natively and [`Budget::wasm`] in wasm.
pub fn budget() -> Budget {
    BUDGET.lock().unwrap_or_else(|e| e.into_inner()).clone().unwrap_or_else(|| {
        if cfg!(target_arch = "wasm32") { Budget::wasm() } else { Budget::unlimited() }
    })
}

/// The memory a command needs: the total at its peak, what it is made of, and how it grows
/// with the number of samples N (for the remedy "use at most N = …").
#[derive(Clone, Debug, PartialEq)]
pub struct Need {
    pub bytes: u64,
    /// The largest parts, by name ("training pairs", "k-means", …), at the peak.
    pub parts: Vec<(&'static str, u64)>,
    /// Bytes per training sample at the peak (0 where the need does not grow with N).
    pub per_sample: u64,
}

/// A size as a person reads it: 80 GB, 4.0 GB, 512 MB, 12 kB (powers of 1000).
pub fn human(bytes: u64) -> String {
    let b = bytes as f64;
    let (v, unit) = if b >= 1e12 {
        (b / 1e12, "TB")
    } else if b >= 1e9 {
        (b / 1e9, "GB")
    } else if b >= 1e6 {
        (b / 1e6, "MB")
    } else if b >= 1e3 {
        (b / 1e3, "kB")
    } else {
        return format!("{bytes} bytes");
    };
    if v >= 100.0 {
        format!("{v:.0} {unit}")
    } else {
        format!("{v:.1} {unit}")
    }
}

/// A whole number with thin spaces every three digits: 95 000 000.
pub fn grouped(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// The peak memory of one retrain ([`crate::pipeline::train`]) of `cfg` on `threads` threads.
/// The stages run one after another: the data stage holds the pairs; the centres stage the
/// pairs, the clustering copy and the k-means; the fit stage the pairs, the streams in flight
/// and the model; the DARE its matrices. The largest of these is the peak.
pub fn retrain(cfg: &TrainConfig, threads: usize) -> Need {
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

/// Checks a need against a budget. The message names what needs it, the need and its parts,
/// the budget and where it comes from, then the remedies, e.g. "N = 2 000 000 000 samples with
/// M = 9 would need 291 GB (training pairs 176 GB, k-means 115 GB); the memory available is
/// 4.0 GB (the address-space limit, ulimit -v): use at most N = 13 000 000, or …".
pub fn check(what: &str, need: &Need, budget: &Budget, remedies: &[String]) -> Result<(), String> {
    if need.bytes <= budget.bytes {
        return Ok(());
    }
    let parts = need.parts.iter().filter(|p| p.1 > 0).map(|(n, b)| format!("{n} {}", human(*b))).collect::<Vec<_>>().join(", ");
    let mut msg = format!(
        "{what} would need {}{}; the memory available is {} ({})",
        human(need.bytes),
        if parts.is_empty() { String::new() } else { format!(" ({parts})") },
        human(budget.bytes),
        budget.source
    );
    let remedies: Vec<&String> = remedies.iter().filter(|r| !r.is_empty()).collect();
    if let Some((first, rest)) = remedies.split_first() {
        msg.push_str(": ");
        msg.push_str(first);
        for (i, r) in rest.iter().enumerate() {
            msg.push_str(if i + 1 == rest.len() { ", or " } else { ", " });
            msg.push_str(r);
        }
    }
    Err(msg)
}

/// The largest N for which `need_at(N)` fits the budget, rounded down to two significant
/// digits so that it is easy to type; None if not even the smallest does.
pub fn largest_fitting(budget: &Budget, lo: usize, hi: usize, need_at: impl Fn(usize) -> u64) -> Option<usize> {
    if need_at(lo) > budget.bytes {
        return None;
    }
    let (mut lo, mut hi) = (lo, hi);
    while lo < hi {
        let mid = lo + (hi - lo).div_ceil(2);
        if need_at(mid) <= budget.bytes { lo = mid } else { hi = mid - 1 }
    }
    Some(round_down(lo as u64) as usize)
}

/// `m` rounded down to its two leading digits (95 312 004 → 95 000 000).
fn round_down(m: u64) -> u64 {
    let mut p = 1u64;
    while m / p >= 100 {
        p *= 10;
    }
    (m / p) * p
}

/// The out-of-memory message of an allocation that failed although the estimate allowed it.
pub fn alloc_failed(what: &str, bytes: u64) -> String {
    format!(
        "out of memory while allocating {} for {what}: the memory available is less than the budget the setting was checked against          (a --max-memory larger than what is free?); use a smaller setting",
        human(bytes)
    )
}

/// `Vec::with_capacity`, failing with [`alloc_failed`]'s message instead of aborting.
pub fn try_vec<T>(n: usize, what: &str) -> Result<Vec<T>, String> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| alloc_failed(what, (n as u64).saturating_mul(std::mem::size_of::<T>() as u64)))?;
    Ok(v)
}

/// `vec![value; n]`, failing with [`alloc_failed`]'s message instead of aborting.
pub fn try_filled<T: Clone>(n: usize, value: T, what: &str) -> Result<Vec<T>, String> {
    let mut v = try_vec(n, what)?;
    v.resize(n, value);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_as_people_write_them() {
        assert_eq!(human(80_000_000_000), "80.0 GB");
        assert_eq!(human(4_000_000_000), "4.0 GB");
        assert_eq!(human(290_000_000_000), "290 GB");
        assert_eq!(human(512), "512 bytes");
        assert_eq!(grouped(95_000_000), "95 000 000");
        assert_eq!(grouped(950), "950");
        assert_eq!(round_down(95_312_004), 95_000_000);
        assert_eq!(round_down(7), 7);
    }

    #[test]
    fn the_paper_setting_fits_and_a_huge_one_is_refused_with_the_largest_that_fits() {
        let cfg = TrainConfig::paper(crate::plant::Scenario::WallsSpring, 2.0, 9, 1.1, 50_000, 1);
        let need = retrain(&cfg, 2);
        assert!(need.bytes > 50_000 * 88 && need.bytes < 20_000_000, "{need:?}");
        let budget = Budget { bytes: 4_000_000_000, source: "the address-space limit".into(), cli: true };
        assert!(check("N = 50 000 samples", &need, &budget, &[]).is_ok());
        let mut big = cfg.clone();
        big.samples = 2_000_000_000;
        let e = check("N = 2 000 000 000 samples", &retrain(&big, 2), &budget, &["use fewer".into(), "".into(), "or that".into()]).unwrap_err();
        assert!(e.starts_with("N = 2 000 000 000 samples would need 291 GB (training pairs 176 GB, k-means 115 GB)"), "{e}");
        assert!(e.ends_with("the memory available is 4.0 GB (the address-space limit): use fewer, or or that"), "{e}");
        // The largest N that fits does, and one a little larger (past the rounding) does not.
        let at = |n: usize| retrain(&TrainConfig { samples: n, ..cfg.clone() }, 2).bytes;
        let n = largest_fitting(&budget, 1, big.samples, at).unwrap();
        assert!(at(n) <= budget.bytes && at((n as f64 * 1.12) as usize) > budget.bytes, "{n}");
        assert_eq!(n, round_down(n as u64) as usize);
        assert_eq!(largest_fitting(&Budget { bytes: 10, ..budget }, 1, 10, at), None);
    }
}
