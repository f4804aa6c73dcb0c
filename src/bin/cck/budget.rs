//! The memory `cck` may use: the smaller of physical memory and the process's address-space
//! limit (`ulimit -v`, less what the process has mapped already), or what `--max-memory` says.
//! Read from the system once at start; every estimate is checked against it
//! (`cck_lab::memory`).

use cck_lab::memory::Budget;

/// Address space the process needs beyond its estimated data: thread stacks, the allocator's
/// per-thread arenas, the binary.
const RESERVE: u64 = 256 << 20;

/// The budget for this process: `max` (from `--max-memory`) if given, else the system's.
pub fn of_process(max: Option<u64>) -> Budget {
    if let Some(bytes) = max {
        return Budget { bytes, source: "--max-memory".into(), cli: true };
    }
    let mut best = Budget { bytes: u64::MAX, source: "no limit found".into(), cli: true };
    if let Some(phys) = physical() {
        best = Budget { bytes: phys, source: "the physical memory".into(), cli: true };
    }
    if let Some(limit) = address_space_limit() {
        let left = limit.saturating_sub(mapped().unwrap_or(0)).saturating_sub(RESERVE);
        if left < best.bytes {
            best = Budget { bytes: left, source: "the address-space limit, ulimit -v".into(), cli: true };
        }
    }
    best
}

#[cfg(unix)]
fn physical() -> Option<u64> {
    // SAFETY: sysconf only reads system constants.
    let (pages, size) = unsafe { (libc::sysconf(libc::_SC_PHYS_PAGES), libc::sysconf(libc::_SC_PAGESIZE)) };
    (pages > 0 && size > 0).then(|| pages as u64 * size as u64)
}

#[cfg(not(unix))]
fn physical() -> Option<u64> {
    None
}

#[cfg(unix)]
fn address_space_limit() -> Option<u64> {
    let mut r = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes the struct it is given.
    let ok = unsafe { libc::getrlimit(libc::RLIMIT_AS, &mut r) } == 0;
    #[allow(clippy::unnecessary_cast)] // rlim_t is u64 on Linux, not on every unix
    (ok && r.rlim_cur != libc::RLIM_INFINITY).then_some(r.rlim_cur as u64)
}

#[cfg(not(unix))]
fn address_space_limit() -> Option<u64> {
    None
}

/// The address space the process has mapped now (Linux; elsewhere unknown).
fn mapped() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmSize:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Parses a size: a number of bytes, or with a unit k, M, G, T (powers of 1000) or Ki, Mi, Gi,
/// Ti (powers of 1024), optionally followed by B: `4G`, `500MB`, `2GiB`, `1.5G`.
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let bad = || format!("'{s}' is not a size; use bytes or a number with k, M, G or T (powers of 1000) or Ki, Mi, Gi, Ti, e.g. 4G");
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num.parse().map_err(|_| bad())?;
    let unit = unit.trim();
    let unit = unit.strip_suffix(['B', 'b']).unwrap_or(unit);
    let mult: f64 = match unit {
        "" => 1.0,
        "k" | "K" => 1e3,
        "M" | "m" => 1e6,
        "G" | "g" => 1e9,
        "T" | "t" => 1e12,
        "Ki" => 1024.0,
        "Mi" => 1024f64.powi(2),
        "Gi" => 1024f64.powi(3),
        "Ti" => 1024f64.powi(4),
        _ => return Err(bad()),
    };
    let bytes = v * mult;
    // Also refuses NaN and infinity.
    if !(1.0..1.8e19).contains(&bytes) {
        return Err(format!("--max-memory {s} is not allowed: give a size of at least 1 byte"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("4G"), Ok(4_000_000_000));
        assert_eq!(parse_size("500MB"), Ok(500_000_000));
        assert_eq!(parse_size("2GiB"), Ok(2 << 30));
        assert_eq!(parse_size("1.5G"), Ok(1_500_000_000));
        assert_eq!(parse_size("123"), Ok(123));
        assert!(parse_size("lots").is_err());
        assert!(parse_size("0").is_err());
        assert!(parse_size("-3G").is_err());
    }
}
