//! Training data (docs/method.md §5): independent one-step pairs of the true plant. Passive pairs
//! (u = 0) for every CCK model; passive plus actuated pairs for the DMDc comparison.

use crate::plant::{step, Integrator, Params, State};
use crate::rng::MatlabRng;
use serde::{Deserialize, Serialize};

/// Sampling ranges (lo, hi) of the five states, in state order x, θ, ẋ, θ̇, F.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataRanges(pub [(f64, f64); 5]);

impl DataRanges {
    /// The authors' ranges: x between the walls (x ≡ 0 when they are off, docs/method.md §14.11; the draw
    /// is still consumed), θ ∈ ±π/3, ẋ, θ̇ ∈ ±1, F ∈ ±10 N.
    pub fn paper(p: &Params) -> DataRanges {
        let x = if p.walls_enabled() {
            (p.x_left, p.x_right)
        } else {
            (0.0, 0.0)
        };
        let th = std::f64::consts::PI / 3.0;
        DataRanges([x, (-th, th), (-1.0, 1.0), (-1.0, 1.0), (-10.0, 10.0)])
    }

    /// The ranges scaled about their centres by `factor` (wider data, an option).
    pub fn widened(&self, factor: f64) -> DataRanges {
        DataRanges(self.0.map(|(lo, hi)| {
            let c = 0.5 * (lo + hi);
            let h = 0.5 * (hi - lo) * factor;
            (c - h, c + h)
        }))
    }

    pub fn validate(&self) -> Result<(), String> {
        const NAMES: [&str; 5] = ["x", "theta", "xdot", "thetadot", "F"];
        for (i, (lo, hi)) in self.0.iter().enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(format!(
                    "data range of {} is ({lo}, {hi}); it must be finite with lo <= hi",
                    NAMES[i]
                ));
            }
        }
        Ok(())
    }

    /// Draws z0 in the order x, θ, ẋ, θ̇, F (one draw each).
    pub fn sample(&self, rng: &mut MatlabRng) -> State {
        std::array::from_fn(|i| rng.uniform(self.0[i].0, self.0[i].1))
    }
}

/// One-step pairs `(z_t, u_t) → z_{t+1}`, stored as rows (the lifted data are never stored).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Pairs {
    pub x_t: Vec<State>,
    pub x_tp1: Vec<State>,
    /// Commands; all zero for passive data.
    pub u: Vec<f64>,
}

impl Pairs {
    pub fn len(&self) -> usize {
        self.x_t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x_t.is_empty()
    }

    /// These buffers with n rows each (values left as they are, new rows zero); buffers far
    /// larger than needed are let go first. Fails with a message, not an abort, where the memory
    /// is not there.
    fn fit_to(self, n: usize) -> Result<Pairs, String> {
        let Pairs { mut x_t, mut x_tp1, mut u } = if self.x_t.capacity() > 2 * n.max(1024) { Pairs::default() } else { self };
        for v in [&mut x_t, &mut x_tp1] {
            v.try_reserve_exact(n.saturating_sub(v.len())).map_err(|_| crate::memory::alloc_failed("the training pairs", bytes(n as u64)))?;
            v.resize(n, [0.0; 5]);
        }
        u.try_reserve_exact(n.saturating_sub(u.len())).map_err(|_| crate::memory::alloc_failed("the training pairs", bytes(n as u64)))?;
        u.resize(n, 0.0);
        Ok(Pairs { x_t, x_tp1, u })
    }

    /// Appends a row; an error where the memory for more rows is not there.
    fn try_push(&mut self, z: State, z1: State, u: f64) -> Result<(), String> {
        if self.x_t.len() == self.x_t.capacity() {
            let more = self.x_t.len().max(1024);
            let want = bytes((self.x_t.len() + more) as u64);
            let fail = |_| crate::memory::alloc_failed("the pairs read from the file", want);
            self.x_t.try_reserve(more).map_err(fail)?;
            self.x_tp1.try_reserve(more).map_err(fail)?;
            self.u.try_reserve(more).map_err(fail)?;
        }
        self.x_t.push(z);
        self.x_tp1.push(z1);
        self.u.push(u);
        Ok(())
    }
}

/// Rows of training data for N samples: N passive pairs, or 2N with the actuated pairs of DMDc.
pub fn rows(samples: usize, actuated: bool) -> usize {
    if actuated { samples.saturating_mul(2) } else { samples }
}

/// Bytes that `rows` rows of pairs hold: z_t and z_t+1 (5 numbers each) and u.
pub fn bytes(rows: u64) -> u64 {
    rows.saturating_mul(((2 * 5 + 1) * std::mem::size_of::<f64>()) as u64)
}

/// Samples per block of the data stage: the draws of a block are made (in stream order) while
/// earlier blocks are stepped on the other cores.
const BLOCK: usize = 2048;

/// N passive pairs: z0 drawn from `ranges`, `X_tp1 = z0 + Δt·f(z0, 0)` (docs/method.md §5.1).
pub fn passive_pairs(p: &Params, integrator: Integrator, dt: f64, ranges: &DataRanges, n: usize, rng: &mut MatlabRng) -> Pairs {
    passive_pairs_in(p, integrator, dt, ranges, n, rng, Pairs::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// [`passive_pairs`], written into the buffers of `buf` (earlier pairs, whose values do not
/// matter): every value is overwritten, so buffers of the right size need no clearing (zeroing
/// fresh buffers is a visible part of the data stage in wasm).
/// Fails where the memory for the pairs is not there.
pub fn passive_pairs_in(p: &Params, integrator: Integrator, dt: f64, ranges: &DataRanges, n: usize, rng: &mut MatlabRng, buf: Pairs) -> Result<Pairs, String> {
    let Pairs { mut x_t, mut x_tp1, mut u } = buf.fit_to(n)?;
    // The draws are sequential (one RNG stream, as MATLAB's), straight into the rows; the
    // plant steps are independent.
    let mut rows = x_t.chunks_mut(BLOCK).zip(x_tp1.chunks_mut(BLOCK));
    crate::par::pipeline(
        n.div_ceil(BLOCK),
        |_| {
            let (z, out) = rows.next().expect("one block per index");
            rng.fill(z.as_flattened_mut());
            z.iter_mut().for_each(|z| ranges.scale(z));
            (&*z, out)
        },
        |_, (z, out)| step_rows(p, integrator, dt, z, None, out),
    );
    u.fill(0.0);
    Ok(Pairs { x_t, x_tp1, u })
}

/// The pairs' data for another pre-filter time constant T (`p.tau`), as if generated afresh:
/// under forward Euler the draws and the mechanical rows of a step do not depend on T, only the
/// filter row does (F⁺ = F + Δt·(u − F)/T, docs/method.md §3), so that row alone is recomputed, with
/// `step`'s exact operations (the same bits as a fresh generation; tested). Under RK4 the stages
/// couple F into every row: `None`, generate the data again.
pub fn refilter(pairs: &mut Pairs, p: &Params, integrator: Integrator, dt: f64) -> Option<()> {
    if integrator != Integrator::Euler {
        return None;
    }
    for ((z, z1), &u) in pairs.x_t.iter().zip(pairs.x_tp1.iter_mut()).zip(&pairs.u) {
        z1[4] = z[4] + dt * ((u - z[4]) / p.tau);
    }
    Some(())
}

/// `out[i]` = one step from `z[i]` with command `u[i]` (0 without `u`).
#[inline]
fn step_rows(p: &Params, integrator: Integrator, dt: f64, z: &[State], u: Option<&[f64]>, out: &mut [State]) {
    for (i, (o, z)) in out.iter_mut().zip(z).enumerate() {
        *o = step(p, z, u.map_or(0.0, |u| u[i]), dt, integrator);
    }
}

impl DataRanges {
    /// Maps five `rand` draws to a state, as [`sample`](Self::sample) does.
    #[inline]
    fn scale(&self, r: &mut State) {
        for (v, (lo, hi)) in r.iter_mut().zip(self.0) {
            *v = lo + (hi - lo) * *v;
        }
    }
}

/// Data for DMDc (docs/method.md §5.2): each z0 gives a passive pair (u = 0) and an actuated one with
/// u ~ U(u_range) drawn after the five state draws; rows are stacked [all passive; all actuated].
pub fn actuated_pairs(
    p: &Params,
    integrator: Integrator,
    dt: f64,
    ranges: &DataRanges,
    u_range: (f64, f64),
    n: usize,
    rng: &mut MatlabRng,
) -> Pairs {
    actuated_pairs_in(p, integrator, dt, ranges, u_range, n, rng, Pairs::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// [`actuated_pairs`] in the buffers of `buf`, as [`passive_pairs_in`].
#[allow(clippy::too_many_arguments)]
pub fn actuated_pairs_in(
    p: &Params,
    integrator: Integrator,
    dt: f64,
    ranges: &DataRanges,
    u_range: (f64, f64),
    n: usize,
    rng: &mut MatlabRng,
    buf: Pairs,
) -> Result<Pairs, String> {
    let Pairs { mut x_t, mut x_tp1, mut u } = buf.fit_to(2 * n)?;
    u[..n].fill(0.0);
    let (z0, z1) = x_t.split_at_mut(n);
    let (x0, x1) = x_tp1.split_at_mut(n);
    let mut rows = z0
        .chunks_mut(BLOCK)
        .zip(z1.chunks_mut(BLOCK))
        .zip(x0.chunks_mut(BLOCK).zip(x1.chunks_mut(BLOCK)))
        .zip(u[n..].chunks_mut(BLOCK));
    // Six draws a sample: z0, then u.
    let mut draws = vec![0.0; 6 * BLOCK];
    crate::par::pipeline(
        n.div_ceil(BLOCK),
        |_| {
            let (((z, copy), out), u) = rows.next().expect("one block per index");
            let d = &mut draws[..6 * z.len()];
            rng.fill(d);
            for ((z, u), d) in z.iter_mut().zip(u.iter_mut()).zip(d.chunks_exact(6)) {
                *z = [d[0], d[1], d[2], d[3], d[4]];
                ranges.scale(z);
                *u = u_range.0 + (u_range.1 - u_range.0) * d[5];
            }
            (&*z, copy, out, &*u)
        },
        |_, (z, copy, (passive, actuated), u)| {
            copy.copy_from_slice(z);
            step_rows(p, integrator, dt, z, None, passive);
            step_rows(p, integrator, dt, z, Some(u), actuated);
        },
    );
    Ok(Pairs { x_t, x_tp1, u })
}

/// Column names of a pairs CSV (as `regression_canonical_data.csv`).
pub const PAIRS_HEADER: [&str; 11] = [
    "x",
    "theta",
    "xdot",
    "thetadot",
    "F",
    "u",
    "x_next",
    "theta_next",
    "xdot_next",
    "thetadot_next",
    "F_next",
];

/// Longest line a pairs CSV may have (a row is about 250 bytes).
pub const MAX_LINE: usize = 64 * 1024;

/// Reads a pairs CSV with header `x,theta,xdot,thetadot,F,u,x_next,…,F_next` (columns by name,
/// any order; `u` may be absent for passive data). Errors name the line and the column.
pub fn read_pairs_csv(text: &str) -> Result<Pairs, String> {
    read_pairs(text.as_bytes())
}

/// [`read_pairs_csv`] from a reader, a line at a time: only the pairs are held, not the text.
/// A line longer than [`MAX_LINE`] bytes is refused (a binary or corrupt file, not a CSV).
pub fn read_pairs(mut reader: impl std::io::BufRead) -> Result<Pairs, String> {
    use std::io::BufRead as _;
    let mut ln = 0usize;
    let mut buf = String::new();
    let mut next_line = move || -> Result<Option<(usize, String)>, String> {
        loop {
            buf.clear();
            let n = std::io::Read::take(&mut reader, MAX_LINE as u64 + 1)
                .read_line(&mut buf)
                .map_err(|e| format!("line {}: {e}", ln + 1))?;
            if n == 0 {
                return Ok(None);
            }
            ln += 1;
            if n > MAX_LINE && !buf.ends_with('\n') {
                return Err(format!("line {ln} is longer than {MAX_LINE} bytes: this is not a pairs CSV"));
            }
            if !buf.trim().is_empty() {
                return Ok(Some((ln - 1, buf.trim_end_matches(['\n', '\r']).to_string())));
            }
        }
    };
    let Some((_, header)) = next_line()? else {
        return Err("the data file is empty: expected a header line and one pair per row".into());
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    let find = |name: &str| cols.iter().position(|c| *c == name);
    let mut idx = [0usize; 11];
    for (i, name) in PAIRS_HEADER.iter().enumerate() {
        match find(name) {
            Some(j) => idx[i] = j,
            None if *name == "u" => idx[i] = usize::MAX,
            None => {
                return Err(format!(
                    "the data header lacks column '{name}'; expected columns {}",
                    PAIRS_HEADER.join(",")
                ))
            }
        }
    }
    let mut out = Pairs::default();
    while let Some((ln, line)) = next_line()? {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != cols.len() {
            return Err(format!(
                "line {}: {} fields, the header has {}",
                ln + 1,
                fields.len(),
                cols.len()
            ));
        }
        let get = |c: usize| -> Result<f64, String> {
            if c == usize::MAX {
                return Ok(0.0);
            }
            let v: f64 = fields[c].parse().map_err(|_| {
                format!(
                    "line {}: column '{}' = '{}' is not a number",
                    ln + 1,
                    cols[c],
                    fields[c]
                )
            })?;
            if !v.is_finite() {
                return Err(format!(
                    "line {}: column '{}' is not finite; every value must be a finite number",
                    ln + 1,
                    cols[c]
                ));
            }
            Ok(v)
        };
        let z: State = [
            get(idx[0])?,
            get(idx[1])?,
            get(idx[2])?,
            get(idx[3])?,
            get(idx[4])?,
        ];
        let u = get(idx[5])?;
        let z1: State = [
            get(idx[6])?,
            get(idx[7])?,
            get(idx[8])?,
            get(idx[9])?,
            get(idx[10])?,
        ];
        out.try_push(z, z1, u)?;
    }
    if out.is_empty() {
        return Err("the data file has a header but no rows".into());
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Scenario, DT};

    #[test]
    fn passive_pairs_obey_the_exact_euler_relations() {
        let p = Params::scenario(Scenario::Walls, 2.0);
        let r = DataRanges::paper(&p);
        let d = passive_pairs(&p, Integrator::Euler, DT, &r, 500, &mut MatlabRng::new(3));
        for (z, z1) in d.x_t.iter().zip(&d.x_tp1) {
            assert_eq!(z1[4], z[4] + DT * ((0.0 - z[4]) / 2.0));
            assert_eq!(z1[0], z[0] + DT * z[2]);
            assert!(z[0] >= -0.2 && z[0] <= 0.2 && z[4].abs() <= 10.0);
        }
        let c = DataRanges::paper(&Params::scenario(Scenario::Canonical, 2.0));
        let d = passive_pairs(&p, Integrator::Euler, DT, &c, 10, &mut MatlabRng::new(3));
        assert!(d.x_t.iter().all(|z| z[0] == 0.0));
    }

    #[test]
    fn pairs_written_into_used_buffers_are_fresh_pairs() {
        let p = Params::scenario(Scenario::WallsSpring, 2.0);
        let r = DataRanges::paper(&p);
        let dirty = |n: usize| Pairs { x_t: vec![[f64::NAN; 5]; n], x_tp1: vec![[7.0; 5]; n], u: vec![3.0; n] };
        // Buffers of the same size, larger, smaller, and far larger (let go).
        for (had, n) in [(3000, 3000), (5000, 3000), (1000, 3000), (100_000, 3000)] {
            let fresh = passive_pairs(&p, Integrator::Euler, DT, &r, n, &mut MatlabRng::new(5));
            assert_eq!(passive_pairs_in(&p, Integrator::Euler, DT, &r, n, &mut MatlabRng::new(5), dirty(had)).unwrap(), fresh, "passive, {had} rows held");
            let fresh = actuated_pairs(&p, Integrator::Euler, DT, &r, (-5.0, 5.0), n, &mut MatlabRng::new(5));
            let used = actuated_pairs_in(&p, Integrator::Euler, DT, &r, (-5.0, 5.0), n, &mut MatlabRng::new(5), dirty(had)).unwrap();
            assert_eq!(used, fresh, "actuated, {had} rows held");
        }
    }

    #[test]
    fn refiltered_pairs_equal_pairs_generated_for_the_new_t() {
        let r = DataRanges::paper(&Params::scenario(Scenario::WallsSpring, 2.0));
        for (from, to) in [(2.0, 3.5), (2.0, 0.05), (7.0, 1.0)] {
            let (p0, p1) = (Params::scenario(Scenario::WallsSpring, from), Params::scenario(Scenario::WallsSpring, to));
            let mut d = passive_pairs(&p0, Integrator::Euler, DT, &r, 3000, &mut MatlabRng::new(4));
            assert_eq!(refilter(&mut d, &p1, Integrator::Euler, DT), Some(()));
            assert_eq!(d, passive_pairs(&p1, Integrator::Euler, DT, &r, 3000, &mut MatlabRng::new(4)), "passive, T {from} → {to}");
            let mut a = actuated_pairs(&p0, Integrator::Euler, DT, &r, (-5.0, 5.0), 3000, &mut MatlabRng::new(4));
            assert!(a.u.iter().any(|&u| u != 0.0));
            refilter(&mut a, &p1, Integrator::Euler, DT).unwrap();
            assert_eq!(a, actuated_pairs(&p1, Integrator::Euler, DT, &r, (-5.0, 5.0), 3000, &mut MatlabRng::new(4)), "actuated, T {from} → {to}");
        }
        let p = Params::scenario(Scenario::WallsSpring, 2.0);
        let mut d = passive_pairs(&p, Integrator::Rk4, DT, &r, 10, &mut MatlabRng::new(4));
        assert_eq!(refilter(&mut d, &p, Integrator::Rk4, DT), None);
    }

    /// The block-wise, pipelined generation equals the plain loop (draw z0 [and u], step) bit for
    /// bit, across block and twist boundaries and for both integrators.
    #[test]
    fn pairs_equal_a_sequential_loop_bit_for_bit() {
        let p = Params::scenario(Scenario::WallsSpring, 2.0);
        let r = DataRanges::paper(&p);
        let bits = |v: &[State]| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
        for (n, integrator) in [(0, Integrator::Euler), (1, Integrator::Euler), (2049, Integrator::Rk4), (5000, Integrator::Euler)] {
            let mut rng = MatlabRng::new(11);
            let (mut z, mut z1, mut za, mut us) = (vec![], vec![], vec![], vec![]);
            for _ in 0..n {
                let s = r.sample(&mut rng);
                z.push(s);
                z1.push(step(&p, &s, 0.0, DT, integrator));
            }
            let d = passive_pairs(&p, integrator, DT, &r, n, &mut MatlabRng::new(11));
            assert_eq!((bits(&d.x_t), bits(&d.x_tp1)), (bits(&z), bits(&z1)), "passive n = {n}");
            assert_eq!(d.u, vec![0.0; n]);
            let mut after = MatlabRng::new(11);
            let _ = passive_pairs(&p, integrator, DT, &r, n, &mut after);
            assert_eq!(after.rand(), rng.rand(), "the stream continues where the loop's does");

            let mut rng = MatlabRng::new(11);
            let (mut z, mut z1) = (vec![], vec![]);
            for _ in 0..n {
                let s = r.sample(&mut rng);
                let u = rng.uniform(-5.0, 5.0);
                z.push(s);
                z1.push(step(&p, &s, 0.0, DT, integrator));
                za.push(step(&p, &s, u, DT, integrator));
                us.push(u);
            }
            let mut after = MatlabRng::new(11);
            let d = actuated_pairs(&p, integrator, DT, &r, (-5.0, 5.0), n, &mut after);
            assert_eq!(bits(&d.x_t), bits(&[z.clone(), z].concat()), "actuated n = {n}");
            assert_eq!(bits(&d.x_tp1), bits(&[z1, za].concat()), "actuated n = {n}");
            assert_eq!(d.u, [vec![0.0; n], us].concat());
            assert_eq!(after.rand(), rng.rand());
        }
    }

    #[test]
    fn csv_errors_name_the_problem() {
        assert!(read_pairs_csv("").unwrap_err().contains("empty"));
        assert!(read_pairs_csv("x,theta\n1,2")
            .unwrap_err()
            .contains("lacks column"));
        let h = PAIRS_HEADER.join(",");
        assert!(read_pairs_csv(&format!("{h}\n1,2,3,4,5,6,7,8,9,10,nan"))
            .unwrap_err()
            .contains("line 2"));
        let ok = read_pairs_csv(&format!("{h}\n1,2,3,4,5,6,7,8,9,10,11")).unwrap();
        assert_eq!(ok.x_tp1[0][4], 11.0);
        assert_eq!(ok.u[0], 6.0);
    }
}
