//! Training data (SPEC §5): independent one-step pairs of the true plant. Passive pairs
//! (u = 0) for every CCK model; passive plus actuated pairs for the DMDc comparison.

use crate::plant::{step, Integrator, Params, State};
use crate::rng::MatlabRng;
use serde::{Deserialize, Serialize};

/// Sampling ranges (lo, hi) of the five states, in state order x, θ, ẋ, θ̇, F.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataRanges(pub [(f64, f64); 5]);

impl DataRanges {
    /// The authors' ranges: x between the walls (x ≡ 0 when they are off, SPEC §14.11; the draw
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

    fn push(&mut self, z: State, z1: State, u: f64) {
        self.x_t.push(z);
        self.x_tp1.push(z1);
        self.u.push(u);
    }
}

/// N passive pairs: z0 drawn from `ranges`, `X_tp1 = z0 + Δt·f(z0, 0)` (SPEC §5.1).
pub fn passive_pairs(p: &Params, integrator: Integrator, dt: f64, ranges: &DataRanges, n: usize, rng: &mut MatlabRng) -> Pairs {
    // The draws are sequential (one RNG stream, as MATLAB's); the plant steps are independent.
    let x_t: Vec<State> = (0..n).map(|_| ranges.sample(rng)).collect();
    let x_tp1 = step_all(p, integrator, dt, &x_t, None);
    Pairs { x_t, x_tp1, u: vec![0.0; n] }
}

/// One plant step from every state (in parallel chunks natively; the order of the results
/// does not depend on the threads).
fn step_all(p: &Params, integrator: Integrator, dt: f64, z: &[State], u: Option<&[f64]>) -> Vec<State> {
    const CHUNK: usize = 8192;
    let idx: Vec<usize> = (0..z.len().div_ceil(CHUNK)).collect();
    crate::par::map(&idx, |&c| {
        let (lo, hi) = (c * CHUNK, ((c + 1) * CHUNK).min(z.len()));
        (lo..hi).map(|i| step(p, &z[i], u.map_or(0.0, |u| u[i]), dt, integrator)).collect::<Vec<_>>()
    })
    .concat()
}

/// Data for DMDc (SPEC §5.2): each z0 gives a passive pair (u = 0) and an actuated one with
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
    let mut z = Vec::with_capacity(n);
    let mut u = Vec::with_capacity(n);
    for _ in 0..n {
        z.push(ranges.sample(rng));
        u.push(rng.uniform(u_range.0, u_range.1));
    }
    let mut x_tp1 = step_all(p, integrator, dt, &z, None);
    x_tp1.extend(step_all(p, integrator, dt, &z, Some(&u)));
    let mut x_t = z.clone();
    x_t.extend(z);
    let mut all_u = vec![0.0; n];
    all_u.extend(u);
    Pairs { x_t, x_tp1, u: all_u }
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

/// Reads a pairs CSV with header `x,theta,xdot,thetadot,F,u,x_next,…,F_next` (columns by name,
/// any order; `u` may be absent for passive data). Errors name the line and the column.
pub fn read_pairs_csv(text: &str) -> Result<Pairs, String> {
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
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
    for (ln, line) in lines {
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
        out.push(z, z1, u);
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
