//! Elementary functions of the hot paths, written in plain f64 arithmetic so that native and
//! wasm builds give bit-identical results (platform `exp` differ in the last bit) and so that
//! the RBF lift — 18 exponentials per training pair — is not bound by a general-purpose libm.

const LOG2E: f64 = std::f64::consts::LOG2_E;
/// ln 2 split (fdlibm's values) so that k·LN2_HI is exact for |k| < 2^11.
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// 1.5·2^52: adding and subtracting it rounds to the nearest integer.
const SHIFT: f64 = 6_755_399_441_055_744.0;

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

/// Cody–Waite reduction x = k·ln2 + r with |r| ≤ ln2/2, a degree-13 Taylor polynomial for e^r
/// (truncation error < 4e-18), then scaling by 2^k through the exponent bits. Branch-free;
/// valid for −708 < x < 709.
#[inline(always)]
fn exp_kernel(x: f64) -> f64 {
    let shifted = x * LOG2E + SHIFT;
    let kf = shifted - SHIFT;
    let r = (x - kf * LN2_HI) - kf * LN2_LO;
    // Horner on 1/n! for n = 13 … 2.
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    // 1 + r + r²·p, with the leading terms kept apart for accuracy.
    let e = 1.0 + (r + r * r * p);
    // k sits in the low mantissa bits of `shifted`; 2^k = (k + 1023) << 52.
    let k = shifted.to_bits().wrapping_sub(SHIFT.to_bits());
    e * f64::from_bits(k.wrapping_add(1023) << 52)
}

/// Elements [`exp_in_place`] takes at a time (the bits do not depend on it). In wasm eight:
/// sixteen put the polynomial and the reduced arguments in 16 vector registers, all that V8
/// gives wasm on x86-64, and spilled (docs/performance.md, "Why the code is shaped so").
#[cfg(not(target_arch = "wasm32"))]
const LANES: usize = 16;
#[cfg(target_arch = "wasm32")]
const LANES: usize = 8;

/// [`exp_kernel`] on `LANES` values at once, the same operations per element in the same order.
#[inline(always)]
fn exp_kernel_n(x: [f64; LANES]) -> [f64; LANES] {
    let shifted = x.map(|x| x * LOG2E + SHIFT);
    let mut r = [0.0; LANES];
    for i in 0..LANES {
        let kf = shifted[i] - SHIFT;
        r[i] = (x[i] - kf * LN2_HI) - kf * LN2_LO;
    }
    let mut p = [1.0 / 6_227_020_800.0; LANES];
    for c in [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
    ] {
        for i in 0..LANES {
            p[i] = p[i] * r[i] + c;
        }
    }
    let mut out = [0.0; LANES];
    for i in 0..LANES {
        let e = 1.0 + (r[i] + r[i] * r[i] * p[i]);
        let k = shifted[i].to_bits().wrapping_sub(SHIFT.to_bits());
        out[i] = e * f64::from_bits(k.wrapping_add(1023) << 52);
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

    /// FNV-1a of exp's bits over `exp_keeps_its_bits`'s sweep.
    const EXP_BITS: u64 = 0xf28a_593e_1693_39c5;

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

    /// The kernel's bits are part of the results: the §IV.B closed loops on the authors' saved
    /// models are chaotic, and a kernel 1 ulp off in a tenth of its values (a table-driven one,
    /// docs/performance.md, "Tried and dropped") moved the reproduced percentages by 2 points. So a faster kernel
    /// must give these bits, not just stay within an ulp.
    #[test]
    fn exp_keeps_its_bits() {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let mut fold = |v: f64| {
            for b in v.to_bits().to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        };
        let xs: Vec<f64> = (0..200_000).map(|i| -60.0 + 0.000_313_7 * i as f64).collect();
        for &x in &xs {
            fold(exp(x));
        }
        let mut v = xs.clone();
        exp_in_place(&mut v);
        v.iter().for_each(|&e| fold(e));
        assert_eq!(h, EXP_BITS, "exp's bits changed (hash {h:#018x}); see this test's comment");
    }
}
