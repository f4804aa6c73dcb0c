//! The fit's fast path of the lift: a block of up to [`LIFT_BLOCK`] states lifted at once,
//! column by column, so that every step vectorises over the samples. Each element is computed
//! with [`Observables::lift_into`]'s arithmetic in its order, so ψ is the same bits (tested in
//! `observables`, `block_lift_is_the_pointwise_lift_bit_for_bit`).

use super::{Kernel, Observables, LIFT_BLOCK, N_STATE};
use crate::plant::State;

impl Observables {
    /// Lifts a block of states at once, column by column: lifted component `skip + k` of
    /// `zs[s]` goes to `out[k·stride + s]` (`zs.len() ≤ LIFT_BLOCK ≤ stride`). The same
    /// arithmetic as [`lift_into`](Self::lift_into), element by element and in the same order,
    /// so ψ is the same bits; but the loops run over the samples, so every step (the
    /// distances, √, the division by ε², the exponential) vectorises over samples instead of
    /// over the few centres. The fit's hot path: it lifts straight into the QR block.
    #[inline(always)]
    pub fn lift_columns(&self, zs: &[State], skip: usize, out: &mut [f64], stride: usize) {
        self.lift_columns_in(zs, skip, out, stride, &mut [[0.0; LIFT_BLOCK]; N_STATE]);
    }

    /// [`lift_columns`](Self::lift_columns) with the caller's scratch for the RBF inputs (any
    /// contents: each call overwrites what it reads), so that a caller lifting many blocks
    /// does not clear 2.5 kB of stack a block.
    #[inline(always)]
    pub fn lift_columns_in(&self, zs: &[State], skip: usize, out: &mut [f64], stride: usize, v: &mut [[f64; LIFT_BLOCK]; N_STATE]) {
        let nb = zs.len();
        assert!(nb <= LIFT_BLOCK && nb <= stride && skip <= N_STATE);
        assert!(out.len() >= (self.lifted_dim() - skip - 1) * stride + nb);
        let d = self.dim();
        let first = N_STATE - d;
        // The fit's case: the lifted states are the RBF inputs, unscaled (coordinate j of the
        // RBF input is lifted component j). One pass over the states fills both.
        let fused = self.scale.is_empty() && first == skip;
        for k in skip..N_STATE {
            let col = &mut out[(k - skip) * stride..(k - skip) * stride + nb];
            if fused {
                for ((o, vo), z) in col.iter_mut().zip(&mut v[k - skip][..nb]).zip(zs) {
                    *o = z[k];
                    *vo = z[k];
                }
            } else {
                for (o, z) in col.iter_mut().zip(zs) {
                    *o = z[k];
                }
            }
        }
        // The RBF input otherwise, one array per coordinate (scaled as in `lift_into`).
        if !fused {
            for (j, vj) in v.iter_mut().enumerate().take(d) {
                let vj = &mut vj[..nb];
                if self.scale.is_empty() {
                    for (o, z) in vj.iter_mut().zip(zs) {
                        *o = z[first + j];
                    }
                } else {
                    let s = self.scale[j];
                    for (o, z) in vj.iter_mut().zip(zs) {
                        *o = z[first + j] / s;
                    }
                }
            }
        }
        let base = N_STATE - skip;
        for i in 0..self.m {
            let c = &self.centers[i * d..(i + 1) * d];
            let g = &mut out[(base + i) * stride..(base + i) * stride + nb];
            match d {
                4 => radial_args::<4>(v, c, self.kernel, self.eps2, g),
                5 => radial_args::<5>(v, c, self.kernel, self.eps2, g),
                _ => {
                    g.iter_mut().for_each(|x| *x = 0.0);
                    for (j, vj) in v.iter().enumerate().take(d) {
                        let cj = c[j];
                        for (gi, &x) in g.iter_mut().zip(&vj[..nb]) {
                            let e = x - cj;
                            *gi += e * e;
                        }
                    }
                    match self.kernel {
                        Kernel::Authors => g.iter_mut().for_each(|x| *x = -x.sqrt() / self.eps2),
                        Kernel::Gaussian => g.iter_mut().for_each(|x| *x = -*x / self.eps2),
                    }
                }
            }
            crate::math::exp_in_place(g);
            if let Some(&o) = self.offset.get(i) {
                g.iter_mut().for_each(|x| *x -= o);
            }
        }
    }
}

/// The exponent of each RBF over a block of states, `g[s]` = −‖v_s − c‖/ε² (authors) or
/// −‖v_s − c‖²/ε² (Gaussian), for D coordinates (`v[j][s]`: coordinate j of state s). One pass
/// per block with the coordinates in registers; the squared distance adds the coordinates in
/// order from 0.0, as [`Observables::lift_into`] does, so the bits are the same.
#[inline(always)]
fn radial_args<const D: usize>(v: &[[f64; LIFT_BLOCK]; N_STATE], c: &[f64], kernel: Kernel, eps2: f64, g: &mut [f64]) {
    let c: [f64; D] = std::array::from_fn(|j| c[j]);
    let nb = g.len().min(LIFT_BLOCK);
    let r2 = |s: usize| {
        let mut r2 = 0.0;
        for j in 0..D {
            let e = v[j][s] - c[j];
            r2 += e * e;
        }
        r2
    };
    match kernel {
        Kernel::Authors => g[..nb].iter_mut().enumerate().for_each(|(s, x)| *x = -r2(s).sqrt() / eps2),
        Kernel::Gaussian => g[..nb].iter_mut().enumerate().for_each(|(s, x)| *x = -r2(s) / eps2),
    }
}
