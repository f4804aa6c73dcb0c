//! MATLAB-compatible random numbers (docs/method.md §4) and the initial-condition generators of docs/method.md §10.
//!
//! MATLAB's default generator is the reference MT19937 ("mt19937ar"); `rng(s)` is
//! `init_genrand(s)` (s = 0 means 5489) and each `rand` is a 53-bit double built from two
//! 32-bit outputs. Reproducing it bit for bit reproduces the authors' evaluation ICs by seed.
//! Written here rather than taken from a crate because the crates seed MT19937 with
//! `init_by_array` (as NumPy does), which does not match MATLAB's `rng(seed)`.

use crate::plant::State;
use serde::{Deserialize, Serialize};

const N: usize = 624;
const M: usize = 397;
const MATRIX_A: u32 = 0x9908_b0df;
const UPPER_MASK: u32 = 0x8000_0000;
const LOWER_MASK: u32 = 0x7fff_ffff;

/// MT19937's output tempering.
#[inline(always)]
fn temper(mut y: u32) -> u32 {
    y ^= y >> 11;
    y ^= (y << 7) & 0x9d2c_5680;
    y ^= (y << 15) & 0xefc6_0000;
    y ^ (y >> 18)
}

/// MATLAB's 53-bit double from two outputs. a·2^26 + b < 2^53 is exact, so the product by 2^-53
/// equals the reference's division by 2^53.
#[inline(always)]
fn to_unit(a: u32, b: u32) -> f64 {
    let a = (a >> 5) as f64;
    let b = (b >> 6) as f64;
    (a * 67_108_864.0 + b) * (1.0 / 9_007_199_254_740_992.0)
}

/// Mersenne Twister MT19937 with MATLAB's seeding and `rand` (docs/method.md §4).
#[derive(Clone)]
pub struct MatlabRng {
    mt: [u32; N],
    mti: usize,
}

impl MatlabRng {
    /// Equivalent of MATLAB `rng(seed)` with the default ("twister") generator.
    pub fn new(seed: u32) -> MatlabRng {
        let s = if seed == 0 { 5489 } else { seed };
        let mut mt = [0u32; N];
        mt[0] = s;
        for i in 1..N {
            mt[i] = 1_812_433_253u32
                .wrapping_mul(mt[i - 1] ^ (mt[i - 1] >> 30))
                .wrapping_add(i as u32);
        }
        MatlabRng { mt, mti: N }
    }

    /// Regenerates the 624-word state. The reference's `(kk + 1) % N` loop split into its three
    /// ranges, with the branch on the low bit made a mask: the same words, and the loops vectorise.
    fn twist(&mut self) {
        #[inline(always)]
        fn next(a: u32, b: u32, far: u32) -> u32 {
            let y = (a & UPPER_MASK) | (b & LOWER_MASK);
            far ^ (y >> 1) ^ ((y & 1).wrapping_neg() & MATRIX_A)
        }
        let mt = &mut self.mt;
        for kk in 0..N - M {
            mt[kk] = next(mt[kk], mt[kk + 1], mt[kk + M]);
        }
        // mt[kk + M − N] was written 227 iterations earlier: a dependence distance the vectoriser allows.
        for kk in N - M..N - 1 {
            mt[kk] = next(mt[kk], mt[kk + 1], mt[kk + M - N]);
        }
        mt[N - 1] = next(mt[N - 1], mt[0], mt[M - 1]);
        self.mti = 0;
    }

    /// `genrand_int32`: the next tempered 32-bit output.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        if self.mti >= N {
            self.twist();
        }
        let y = self.mt[self.mti];
        self.mti += 1;
        temper(y)
    }

    /// MATLAB `rand`: `(a·2^26 + b) / 2^53` with a = u32 >> 5, b = u32 >> 6, in (0, 1).
    #[inline]
    pub fn rand(&mut self) -> f64 {
        let a = self.next_u32();
        let b = self.next_u32();
        to_unit(a, b)
    }

    /// Fills `out` with successive [`rand`](Self::rand) draws (the same values in the same order),
    /// a state block at a time: the tempering and conversion loop vectorises.
    pub fn fill(&mut self, out: &mut [f64]) {
        let mut i = 0;
        while i < out.len() {
            if self.mti >= N {
                self.twist();
            }
            let k = ((N - self.mti) / 2).min(out.len() - i);
            if k == 0 {
                // One word left before a twist (only after an odd number of `next_u32`).
                out[i] = self.rand();
                i += 1;
                continue;
            }
            // Temper first (four lanes wide), then pair up: faster than tempering by pairs.
            let mut t = [0u32; N];
            let t = &mut t[..2 * k];
            for (t, &w) in t.iter_mut().zip(&self.mt[self.mti..self.mti + 2 * k]) {
                *t = temper(w);
            }
            for (o, w) in out[i..i + k].iter_mut().zip(t.chunks_exact(2)) {
                *o = to_unit(w[0], w[1]);
            }
            self.mti += 2 * k;
            i += k;
        }
    }

    /// `lo + (hi − lo)·rand`, a uniform draw on (lo, hi); consumes one `rand` even when lo = hi.
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.rand()
    }

    /// A uniform index in `0..n` (n > 0), from one `rand`.
    pub fn index(&mut self, n: usize) -> usize {
        ((self.rand() * n as f64) as usize).min(n - 1)
    }
}

/// The initial-condition generators of docs/method.md §10, by name; r1, r2, … are successive `rand`
/// draws after `rng(seed)`; a literal 0 component consumes no draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IcGenerator {
    /// S1 batch: (0.2(r1−½), 0, 2(r2−½), 2(r3−½), r4), F0 ∈ [0, 1].
    Canonical,
    /// S2 batch: (0.2(r1−½), 0, 2(r2−½), 2(r3−½), r4 − ½).
    Walls,
    /// S3 batch: (0.2(r1−½), (π/2)(r2−½), 2(r3−½), 2(r4−½), r5).
    WallsSpring,
    /// S3 single-trial script that produced the Fig. 6 CSVs: as `WallsSpring` with F0 = r5 − ½.
    Fig6,
}

impl IcGenerator {
    pub const ALL: [IcGenerator; 4] = [
        IcGenerator::Canonical,
        IcGenerator::Walls,
        IcGenerator::WallsSpring,
        IcGenerator::Fig6,
    ];

    pub fn name(self) -> &'static str {
        match self {
            IcGenerator::Canonical => "canonical",
            IcGenerator::Walls => "walls",
            IcGenerator::WallsSpring => "walls-spring",
            IcGenerator::Fig6 => "fig6",
        }
    }

    /// The batch generator the authors used for a scenario.
    pub fn for_scenario(s: crate::plant::Scenario) -> IcGenerator {
        match s {
            crate::plant::Scenario::Canonical => IcGenerator::Canonical,
            crate::plant::Scenario::Walls => IcGenerator::Walls,
            crate::plant::Scenario::WallsSpring => IcGenerator::WallsSpring,
        }
    }

    /// The initial state after `rng(seed)`.
    pub fn generate(self, seed: u32) -> State {
        let mut r = MatlabRng::new(seed);
        let pi = std::f64::consts::PI;
        match self {
            IcGenerator::Canonical => {
                let x = 0.2 * (r.rand() - 0.5);
                let xd = 2.0 * (r.rand() - 0.5);
                let thd = 2.0 * (r.rand() - 0.5);
                [x, 0.0, xd, thd, r.rand()]
            }
            IcGenerator::Walls => {
                let x = 0.2 * (r.rand() - 0.5);
                let xd = 2.0 * (r.rand() - 0.5);
                let thd = 2.0 * (r.rand() - 0.5);
                [x, 0.0, xd, thd, r.rand() - 0.5]
            }
            IcGenerator::WallsSpring | IcGenerator::Fig6 => {
                let x = 0.2 * (r.rand() - 0.5);
                let th = pi / 2.0 * (r.rand() - 0.5);
                let xd = 2.0 * (r.rand() - 0.5);
                let thd = 2.0 * (r.rand() - 0.5);
                let f = if self == IcGenerator::Fig6 {
                    r.rand() - 0.5
                } else {
                    r.rand()
                };
                [x, th, xd, thd, f]
            }
        }
    }
}

impl std::str::FromStr for IcGenerator {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        IcGenerator::ALL
            .into_iter()
            .find(|g| g.name() == s)
            .ok_or_else(|| {
                format!("unknown IC generator '{s}'; allowed: canonical, walls, walls-spring, fig6")
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_matlab_check_values() {
        let cases: [(u32, &[f64]); 3] = [
            (
                0,
                &[
                    0.8147236863931789,
                    0.9057919370756192,
                    0.12698681629350606,
                    0.9133758561390194,
                    0.6323592462254095,
                ],
            ),
            (
                5,
                &[
                    0.22199317108973948,
                    0.8707323061773764,
                    0.20671915533942642,
                    0.9186109079379216,
                    0.48841118879482914,
                ],
            ),
            (1, &[0.417022004702574, 0.7203244934421581]),
        ];
        for (seed, want) in cases {
            let mut r = MatlabRng::new(seed);
            for &w in want {
                assert_eq!(r.rand(), w, "seed {seed}");
            }
        }
    }

    /// mt19937ar as published (modulo-indexed twist, tempering per output).
    fn reference_u32s(seed: u32, count: usize) -> Vec<u32> {
        let mut mt = MatlabRng::new(seed).mt;
        let mut out = Vec::with_capacity(count);
        let mut mti = N;
        while out.len() < count {
            if mti >= N {
                for kk in 0..N {
                    let y = (mt[kk] & UPPER_MASK) | (mt[(kk + 1) % N] & LOWER_MASK);
                    mt[kk] = mt[(kk + M) % N] ^ (y >> 1) ^ if y & 1 == 0 { 0 } else { MATRIX_A };
                }
                mti = 0;
            }
            let mut y = mt[mti];
            mti += 1;
            y ^= y >> 11;
            y ^= (y << 7) & 0x9d2c_5680;
            y ^= (y << 15) & 0xefc6_0000;
            y ^= y >> 18;
            out.push(y);
        }
        out
    }

    #[test]
    fn twist_and_fill_match_the_reference_generator() {
        let want = reference_u32s(5489, 624 * 7 + 5);
        let mut r = MatlabRng::new(0);
        assert!(want.iter().all(|&w| r.next_u32() == w));
        let unit = |a: u32, b: u32| ((a >> 5) as f64 * 67_108_864.0 + (b >> 6) as f64) / 9_007_199_254_740_992.0;
        // fill = successive rand, whatever the slice lengths and an odd word offset (a block
        // then straddles the twist).
        for skip in [0, 1] {
            let mut r = MatlabRng::new(0);
            for _ in 0..skip {
                r.next_u32();
            }
            let mut got = Vec::new();
            for len in [0, 1, 311, 312, 313, 1000, 7] {
                let mut v = vec![0.0; len];
                r.fill(&mut v);
                got.extend(v);
            }
            let w = &want[skip..];
            for (i, g) in got.iter().enumerate() {
                assert_eq!(g.to_bits(), unit(w[2 * i], w[2 * i + 1]).to_bits(), "skip {skip}, draw {i}");
            }
        }
    }

    #[test]
    fn long_streams_cross_the_twist_boundary() {
        let mut r = MatlabRng::new(7);
        let v: Vec<f64> = (0..2000).map(|_| r.rand()).collect();
        assert!(v.iter().all(|&x| x > 0.0 && x < 1.0));
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        assert!((mean - 0.5).abs() < 0.03);
    }
}
