//! Radial basis observables and the lifted state ψ(z) (docs/method.md §6, paper eqs. 18/24).
//!
//! `ψ(z) = (x, θ, ẋ, θ̇, F, g_1(v), …, g_M(v))`: the raw state first in its natural order
//! (F is 5th, not first as in the paper), then M RBFs. With `nox` the RBFs see
//! v = (θ, ẋ, θ̇, F); otherwise v is the whole state.

use crate::plant::State;
use serde::{Deserialize, Serialize};

// The block lift (`Observables::lift_columns`), the fit's fast path, tested equal to `lift_into`.
mod block;

/// Number of raw plant-plus-filter states at the head of the lifted vector.
pub const N_STATE: usize = 5;

/// Most states [`Observables::lift_columns`] lifts in one call.
pub const LIFT_BLOCK: usize = 64;

/// The radial function of the observables.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kernel {
    /// The authors' kernel `g(v) = exp(−‖v − c‖₂ / ε²)`: plain (not squared) distance over ε²,
    /// an exponential kernel of length scale ε² (docs/method.md §6.1, §14.1). All saved models use it.
    #[default]
    Authors,
    /// A true Gaussian `g(v) = exp(−‖v − c‖₂² / ε²)`. Not the paper's; an option.
    Gaussian,
}

impl std::str::FromStr for Kernel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "authors" | "exponential" => Ok(Kernel::Authors),
            "gaussian" => Ok(Kernel::Gaussian),
            _ => Err(format!("unknown kernel '{s}'; allowed: authors, gaussian")),
        }
    }
}

/// The observables of one model: kernel, dilation ε, `nox` flag and the M centres.
#[derive(Clone, Debug, PartialEq)]
pub struct Observables {
    pub kernel: Kernel,
    /// RBF dilation / shape parameter ε (the `eps_*` of the authors' file names).
    pub epsilon: f64,
    /// `nox_bool`: the RBFs do not see x (models trained without walls, docs/method.md §6.2).
    pub nox: bool,
    /// Centres, row-major, `m × dim` with dim = 4 (nox) or 5.
    centers: Vec<f64>,
    /// The same, transposed (`dim × m`), so the distance loop runs over centres and vectorises.
    centers_t: Vec<f64>,
    m: usize,
    /// 1/ε² is not precomputed: the authors divide by ε², and dividing keeps ψ bit-identical.
    eps2: f64,
    /// g(0) per observable when the lift is centred (empty: the authors' lift).
    offset: Vec<f64>,
    /// Per-coordinate scale of the RBF input when the states are scaled (empty: the authors'
    /// unscaled states). The RBFs then see v / s, and the centres live in those scaled units.
    scale: Vec<f64>,
}

impl Observables {
    /// Builds the observables; `centers` are M rows of `input_dim(nox)` values.
    pub fn new(
        kernel: Kernel,
        epsilon: f64,
        nox: bool,
        centers: &[Vec<f64>],
    ) -> Result<Self, String> {
        if !(epsilon.is_finite() && epsilon > 0.0) {
            return Err(format!(
                "epsilon = {epsilon} is not allowed: the RBF dilation must be a finite number > 0"
            ));
        }
        let dim = Self::input_dim(nox);
        let mut flat = Vec::with_capacity(centers.len() * dim);
        for (i, c) in centers.iter().enumerate() {
            if c.len() != dim {
                return Err(format!(
                    "centre {} has {} values; with nox = {} each centre must have {dim} ({})",
                    i + 1,
                    c.len(),
                    nox,
                    if nox {
                        "θ, ẋ, θ̇, F"
                    } else {
                        "x, θ, ẋ, θ̇, F"
                    }
                ));
            }
            if c.iter().any(|v| !v.is_finite()) {
                return Err(format!("centre {} has a non-finite value", i + 1));
            }
            flat.extend_from_slice(c);
        }
        let m = centers.len();
        let centers_t = (0..dim * m).map(|k| flat[(k % m) * dim + k / m]).collect();
        Ok(Observables { kernel, epsilon, nox, centers: flat, centers_t, m, eps2: epsilon * epsilon, offset: Vec::new(), scale: Vec::new() })
    }

    /// State scaling, an option beyond the paper: the RBFs see v / s (s per coordinate of v, e.g.
    /// the standard deviation of the training states), so that ε means the same along x, θ, ẋ,
    /// θ̇ and F although their ranges differ by two orders of magnitude (F spans ±100 N, θ ±0.4
    /// rad). The centres must be given in the scaled units. Apply before `centered`.
    pub fn with_scale(mut self, scale: &[f64]) -> Result<Self, String> {
        let d = self.dim();
        if scale.len() != d {
            return Err(format!(
                "the state scale has {} values; with nox = {} it must have {d}",
                scale.len(),
                self.nox
            ));
        }
        if let Some(s) = scale.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(format!("state scale {s} is not allowed: each scale must be a finite number > 0"));
        }
        self.scale = scale.to_vec();
        Ok(self)
    }

    /// The state scale (empty when the states are not scaled).
    pub fn scale(&self) -> &[f64] {
        &self.scale
    }

    /// The centred lift g_i(v) − g_i(0), an option beyond the paper: ψ(0) = 0, so u = −K·ψ is 0
    /// at the origin and the closed loop can settle there instead of at the small offset the
    /// authors' lift leaves (docs/method.md §10, last paragraph).
    pub fn centered(mut self) -> Self {
        self.offset.clear();
        let mut psi = vec![0.0; self.lifted_dim()];
        self.lift_into(&[0.0; 5], &mut psi);
        self.offset = psi[N_STATE..].to_vec();
        self
    }

    pub fn is_centered(&self) -> bool {
        !self.offset.is_empty()
    }

    /// Dimension of the RBF input v: 4 with `nox`, 5 otherwise.
    pub fn input_dim(nox: bool) -> usize {
        if nox {
            4
        } else {
            5
        }
    }

    /// Number of observables M.
    pub fn m(&self) -> usize {
        self.m
    }

    /// Lifted dimension 5 + M.
    pub fn lifted_dim(&self) -> usize {
        N_STATE + self.m
    }

    pub fn dim(&self) -> usize {
        Self::input_dim(self.nox)
    }

    /// Centre i as a slice.
    pub fn center(&self, i: usize) -> &[f64] {
        let d = self.dim();
        &self.centers[i * d..(i + 1) * d]
    }

    pub fn centers(&self) -> Vec<Vec<f64>> {
        (0..self.m).map(|i| self.center(i).to_vec()).collect()
    }

    /// The RBF input v of a state.
    #[inline]
    pub fn rbf_input<'a>(&self, z: &'a State) -> &'a [f64] {
        if self.nox {
            &z[1..]
        } else {
            &z[..]
        }
    }

    /// Writes ψ(z) into `out` (length 5 + M).
    #[inline(always)]
    pub fn lift_into(&self, z: &State, out: &mut [f64]) {
        debug_assert_eq!(out.len(), self.lifted_dim());
        out[..N_STATE].copy_from_slice(z);
        let mut scaled = [0.0; N_STATE];
        let v = if self.scale.is_empty() {
            self.rbf_input(z)
        } else {
            let raw = self.rbf_input(z);
            for ((o, &x), &s) in scaled.iter_mut().zip(raw).zip(&self.scale) {
                *o = x / s;
            }
            &scaled[..raw.len()]
        };
        let d = v.len();
        let g = &mut out[N_STATE..];
        // Squared distances, then one pass each for the radial map and the exp. For many
        // centres the sums run one coordinate at a time over all centres (vectorisable); for
        // few, centre by centre (less loop overhead). Both add the coordinates in the same
        // order, so ψ is the same bits either way.
        let m = self.m;
        if m >= 16 {
            g.iter_mut().for_each(|x| *x = 0.0);
            for (j, &vj) in v.iter().enumerate().take(d) {
                for (gi, &c) in g.iter_mut().zip(&self.centers_t[j * m..(j + 1) * m]) {
                    let e = vj - c;
                    *gi += e * e;
                }
            }
        } else {
            for (gi, c) in g.iter_mut().zip(self.centers.chunks_exact(d)) {
                let mut r2 = 0.0;
                for j in 0..d {
                    let e = v[j] - c[j];
                    r2 += e * e;
                }
                *gi = r2;
            }
        }
        match self.kernel {
            Kernel::Authors => g.iter_mut().for_each(|x| *x = -x.sqrt() / self.eps2),
            Kernel::Gaussian => g.iter_mut().for_each(|x| *x = -*x / self.eps2),
        }
        crate::math::exp_in_place(g);
        if !self.offset.is_empty() {
            g.iter_mut().zip(&self.offset).for_each(|(x, o)| *x -= o);
        }
    }

    /// The argument of the exponential of observable i at z, times ε²: ‖v − c_i‖ for the
    /// authors' kernel, ‖v − c_i‖² for the Gaussian (in scaled units when the states are
    /// scaled). g_i(z) underflows to 0 once this exceeds about 745·ε².
    pub fn radial_arg(&self, z: &State, i: usize) -> f64 {
        let raw = self.rbf_input(z);
        let c = self.center(i);
        let mut r2 = 0.0;
        for j in 0..raw.len() {
            let v = if self.scale.is_empty() { raw[j] } else { raw[j] / self.scale[j] };
            r2 += (v - c[j]) * (v - c[j]);
        }
        match self.kernel {
            Kernel::Authors => r2.sqrt(),
            Kernel::Gaussian => r2,
        }
    }

    /// ψ(z) as a new vector.
    pub fn lift(&self, z: &State) -> Vec<f64> {
        let mut out = vec![0.0; self.lifted_dim()];
        self.lift_into(z, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn authors_kernel_uses_plain_distance_over_eps_squared() {
        let obs =
            Observables::new(Kernel::Authors, 2.0, true, &[vec![0.0, 0.0, 3.0, 4.0]]).unwrap();
        let psi = obs.lift(&[9.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(&psi[..5], &[9.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(psi[5], (-5.0f64 / 4.0).exp());
        let g = Observables::new(Kernel::Gaussian, 2.0, true, &[vec![0.0, 0.0, 3.0, 4.0]]).unwrap();
        assert!((g.lift(&[0.0; 5])[5] - (-25.0f64 / 4.0).exp()).abs() < 1e-18);
    }

    #[test]
    fn scaled_states_divide_the_rbf_input() {
        let c = vec![vec![0.0, 1.0, 1.0, 2.0]];
        let obs = Observables::new(Kernel::Authors, 1.5, true, &c).unwrap().with_scale(&[1.0, 2.0, 4.0, 8.0]).unwrap();
        let z = [7.0, 0.0, 2.0, 4.0, 16.0];
        // v / s = (0, 1, 1, 2) sits on the centre: g = 1, and the raw state is unscaled.
        assert_eq!(obs.lift(&z), vec![7.0, 0.0, 2.0, 4.0, 16.0, 1.0]);
        let plain = Observables::new(Kernel::Authors, 1.5, true, &c).unwrap();
        assert!(plain.lift(&z)[5] < 1e-2);
        assert!(Observables::new(Kernel::Authors, 1.5, true, &c).unwrap().with_scale(&[1.0; 5]).is_err());
        assert!(Observables::new(Kernel::Authors, 1.5, true, &c).unwrap().with_scale(&[1.0, 0.0, 1.0, 1.0]).is_err());
    }

    #[test]
    fn block_lift_is_the_pointwise_lift_bit_for_bit() {
        let mut rng = crate::rng::MatlabRng::new(7);
        for (nox, m) in [(true, 3), (false, 9), (false, 25), (true, 60)] {
            let d = Observables::input_dim(nox);
            let c: Vec<Vec<f64>> = (0..m).map(|_| (0..d).map(|_| rng.uniform(-3.0, 3.0)).collect()).collect();
            let zs: Vec<State> = (0..LIFT_BLOCK - 3).map(|_| std::array::from_fn(|_| rng.uniform(-3.0, 3.0))).collect();
            let variants = [
                Observables::new(Kernel::Authors, 1.1, nox, &c).unwrap(),
                Observables::new(Kernel::Gaussian, 0.4, nox, &c).unwrap(),
                Observables::new(Kernel::Authors, 0.05, nox, &c).unwrap(), // underflowing exponentials
                Observables::new(Kernel::Authors, 2.0, nox, &c).unwrap().with_scale(&vec![0.3; d]).unwrap().centered(),
            ];
            // The scratch starts as NaN and keeps what earlier lifts left in it: a lift must
            // not read what it did not write.
            let mut scratch = [[f64::NAN; LIFT_BLOCK]; N_STATE];
            for obs in variants {
                for skip in [0, 1] {
                    let stride = LIFT_BLOCK + 5;
                    let mut out = vec![f64::NAN; (obs.lifted_dim() - skip) * stride];
                    obs.lift_columns_in(&zs, skip, &mut out, stride, &mut scratch);
                    let mut fresh = vec![f64::NAN; out.len()];
                    obs.lift_columns(&zs, skip, &mut fresh, stride);
                    assert!(out.iter().zip(&fresh).all(|(a, b)| a.to_bits() == b.to_bits()));
                    for (s, z) in zs.iter().enumerate() {
                        let psi = obs.lift(z);
                        for k in skip..obs.lifted_dim() {
                            assert_eq!(out[(k - skip) * stride + s].to_bits(), psi[k].to_bits(), "sample {s}, component {k}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn rejects_bad_centres() {
        assert!(Observables::new(Kernel::Authors, 1.0, true, &[vec![0.0; 5]]).is_err());
        assert!(Observables::new(Kernel::Authors, 0.0, false, &[vec![0.0; 5]]).is_err());
        assert!(Observables::new(Kernel::Authors, 1.0, false, &[vec![f64::NAN; 5]]).is_err());
    }
}
