//! Elementary functions of the hot paths, written in plain f64 arithmetic so that native and
//! wasm builds give bit-identical results (platform `exp` differ in the last bit) and so that
//! the RBF lift — 18 exponentials per training pair — is not bound by a general-purpose libm.

/// Table entries per octave: e^x = 2^(k/N) · e^r with |r| ≤ ln2/(2N).
const N: usize = 32;
/// N/ln 2.
const N_LOG2E: f64 = 32.0 * std::f64::consts::LOG2_E;
/// ln2/N split (fdlibm's ln 2 halves over N, exact scalings) so that k·LN2_N_HI is exact for
/// |k| < 2^21 (LN2_HI has 32 significant bits).
const LN2_N_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000) / 32.0;
const LN2_N_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76) / 32.0;
/// 1.5·2^52: adding and subtracting it rounds to the nearest integer.
const SHIFT: f64 = 6_755_399_441_055_744.0;
/// 2^(j/N) for j = 0 … N − 1 as the nearest f64 (HI) and the nearest f64 to the rest (LO):
/// HI + LO is 2^(j/N) to about 2^-106 (computed with 80-digit decimals; the values of fdlibm's
/// exp2 table).
const T_HI: [f64; N] = bits([
    0x3ff0000000000000, 0x3ff059b0d3158574, 0x3ff0b5586cf9890f, 0x3ff11301d0125b51,
    0x3ff172b83c7d517b, 0x3ff1d4873168b9aa, 0x3ff2387a6e756238, 0x3ff29e9df51fdee1,
    0x3ff306fe0a31b715, 0x3ff371a7373aa9cb, 0x3ff3dea64c123422, 0x3ff44e086061892d,
    0x3ff4bfdad5362a27, 0x3ff5342b569d4f82, 0x3ff5ab07dd485429, 0x3ff6247eb03a5585,
    0x3ff6a09e667f3bcd, 0x3ff71f75e8ec5f74, 0x3ff7a11473eb0187, 0x3ff82589994cce13,
    0x3ff8ace5422aa0db, 0x3ff93737b0cdc5e5, 0x3ff9c49182a3f090, 0x3ffa5503b23e255d,
    0x3ffae89f995ad3ad, 0x3ffb7f76f2fb5e47, 0x3ffc199bdd85529c, 0x3ffcb720dcef9069,
    0x3ffd5818dcfba487, 0x3ffdfc97337b9b5f, 0x3ffea4afa2a490da, 0x3fff50765b6e4540,
]);
const T_LO: [f64; N] = bits([
    0x0000000000000000, 0x3c8d73e2a475b465, 0x3c98a62e4adc610b, 0xbc96c51039449b3a,
    0xbc819041b9d78a76, 0x3c9e016e00a2643c, 0x3c99b07eb6c70573, 0x3c8612e8afad1255,
    0x3c86f46ad23182e4, 0xbc963aeabf42eae2, 0x3c8ada0911f09ebc, 0x3c489b7a04ef80d0,
    0x3c7d4397afec42e2, 0xbc807abe1db13cad, 0x3c96324c054647ad, 0xbc9383c17e40b497,
    0xbc9bdd3413b26456, 0xbc816e4786887a99, 0xbc841577ee04992f, 0xbc9d4c1dd41532d8,
    0x3c96e9f156864b27, 0xbc675fc781b57ebc, 0x3c7c7c46b071f2be, 0xbc9d2f6edb8d41e1,
    0x3c97a1cd345dcc81, 0xbc75584f7e54ac3b, 0x3c811065895048dd, 0x3c7503cbd1e949db,
    0x3c82ed02d75b3707, 0xbc91a5cd4f184b5c, 0xbc9e9c23179c2893, 0x3c99d3e12dd8a18b,
]);

const fn bits(b: [u64; N]) -> [f64; N] {
    let mut out = [0.0; N];
    let mut i = 0;
    while i < N {
        out[i] = f64::from_bits(b[i]);
        i += 1;
    }
    out
}

/// e^x to within 1 ulp on the whole f64 range (inf above 709.78, 0 below −745.13).
#[inline]
pub fn exp(x: f64) -> f64 {
    if x > -708.0 && x < 709.0 {
        exp_kernel(x)
    } else {
        exp_edge(x)
    }
}

/// e^x for every element of `v`, in place; bit-identical to [`exp`] element by element. The
/// common case (all arguments in the normal range) runs a branch-free loop that the compiler
/// vectorises; otherwise it falls back to the scalar function.
#[inline(always)]
pub fn exp_in_place(v: &mut [f64]) {
    // A fold, not `all`: without the early exit the range test vectorises too.
    if v.iter().fold(true, |ok, &x| ok & (x > -708.0) & (x < 709.0)) {
        // `LANES` at a time, step by step: each Horner step is then sixteen independent
        // products natively (four ymm registers with AVX2, two zmm with AVX-512; eight in wasm,
        // four f64x2 vectors), not one dependent chain per vector, so the loop runs at the
        // vector units' throughput rather than their latency. Per element the operations are
        // exactly `exp_kernel`'s.
        let mut chunks = v.chunks_exact_mut(LANES);
        for c in &mut chunks {
            let x: &mut [f64; LANES] = c.try_into().unwrap();
            *x = exp_kernel_n(*x);
        }
        chunks.into_remainder().iter_mut().for_each(|x| *x = exp_kernel(*x));
    } else {
        v.iter_mut().for_each(|x| *x = exp(*x));
    }
}

/// Cody–Waite reduction x = (32m + j)·ln2/32 + r with |r| ≤ ln2/64, a degree-6 Taylor
/// polynomial for q = e^r − 1 (truncation error < 4e-18), then e^x = 2^m·(T + (T·q + τ)) with
/// T + τ = 2^(j/32) from the table. Within about 0.51 ulp: the last addition rounds once, and
/// every error before it is far below an ulp. Until the nineteenth session: no table and a
/// degree-13 polynomial on |r| ≤ ln2/2, twice the multiplications (the lift's exponentials
/// were a fifth of the fit in wasm). Branch-free; valid for −708 < x < 709, where the scale
/// 2^m stays normal.
#[inline(always)]
fn exp_kernel(x: f64) -> f64 {
    let shifted = x * N_LOG2E + SHIFT;
    let kf = shifted - SHIFT;
    let r = (x - kf * LN2_N_HI) - kf * LN2_N_LO;
    // Horner on 1/n! for n = 6 … 2, then q = r + r²·p = e^r − 1.
    let mut p = 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    let q = r + r * r * p;
    // k = 32m + j sits in the low mantissa bits of `shifted` (two's complement).
    let k = shifted.to_bits().wrapping_sub(SHIFT.to_bits());
    let j = (k & (N as u64 - 1)) as usize;
    let m = (k as i64) >> 5;
    let (hi, lo) = (T_HI[j], T_LO[j]);
    (hi + (hi * q + lo)) * f64::from_bits(((m + 1023) as u64) << 52)
}

/// Elements [`exp_in_place`] takes at a time (the bits do not depend on it). In wasm eight:
/// sixteen put the polynomial and the reduced arguments in 16 vector registers, all that V8
/// gives wasm on x86-64, and spilled; with eight the fit at the paper's settings took
/// 27.7–28.2 ms in Node against 28.9–29.5 ms (four: the same as eight).
#[cfg(not(target_arch = "wasm32"))]
const LANES: usize = 16;
#[cfg(target_arch = "wasm32")]
const LANES: usize = 8;

/// [`exp_kernel`] on `LANES` values at once, the same operations per element in the same order.
#[inline(always)]
fn exp_kernel_n(x: [f64; LANES]) -> [f64; LANES] {
    let shifted = x.map(|x| x * N_LOG2E + SHIFT);
    let mut r = [0.0; LANES];
    for i in 0..LANES {
        let kf = shifted[i] - SHIFT;
        r[i] = (x[i] - kf * LN2_N_HI) - kf * LN2_N_LO;
    }
    let mut p = [1.0 / 720.0; LANES];
    for c in [1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5] {
        for i in 0..LANES {
            p[i] = p[i] * r[i] + c;
        }
    }
    let mut out = [0.0; LANES];
    for i in 0..LANES {
        let q = r[i] + r[i] * r[i] * p[i];
        let k = shifted[i].to_bits().wrapping_sub(SHIFT.to_bits());
        let j = (k & (N as u64 - 1)) as usize;
        let m = (k as i64) >> 5;
        let (hi, lo) = (T_HI[j], T_LO[j]);
        out[i] = (hi + (hi * q + lo)) * f64::from_bits(((m + 1023) as u64) << 52);
    }
    out
}

/// The tails: overflow, underflow to subnormals or zero, NaN.
#[cold]
fn exp_edge(x: f64) -> f64 {
    libm::exp(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn exp_is_within_one_ulp_of_libm() {
        let mut worst = 0;
        let mut x = -750.0;
        while x < 710.0 {
            let (a, b) = (exp(x), libm::exp(x));
            worst = worst.max(ulps(a, b));
            x += 0.000_731_3;
        }
        // The RBF range: −‖v−c‖/ε² in [−50, 0].
        for i in 0..1_000_000 {
            let x = -50.0 * (i as f64) / 1e6;
            worst = worst.max(ulps(exp(x), libm::exp(x)));
        }
        assert!(worst <= 1, "worst {worst} ulps");
        // 10 007: whole groups of `LANES` and a remainder.
        let xs: Vec<f64> = (0..10_007).map(|i| -40.0 + 0.0071 * i as f64).collect();
        let mut v = xs.clone();
        exp_in_place(&mut v);
        for (x, e) in xs.iter().zip(&v) {
            assert_eq!(exp(*x).to_bits(), e.to_bits(), "x = {x}");
        }
        let mut edge = vec![-800.0, -1.0, 800.0];
        exp_in_place(&mut edge);
        assert_eq!(edge, vec![0.0, exp(-1.0), f64::INFINITY]);
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-1000.0), 0.0);
        assert_eq!(exp(1000.0), f64::INFINITY);
        assert!(exp(f64::NAN).is_nan());
    }
}
