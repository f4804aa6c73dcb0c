//! MATLAB-compatible random numbers (SPEC §4) and the initial-condition generators of SPEC §10.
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

/// Mersenne Twister MT19937 with MATLAB's seeding and `rand` (SPEC §4).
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

    fn twist(&mut self) {
        let mag = |y: u32| if y & 1 == 0 { 0 } else { MATRIX_A };
        for kk in 0..N {
            let y = (self.mt[kk] & UPPER_MASK) | (self.mt[(kk + 1) % N] & LOWER_MASK);
            self.mt[kk] = self.mt[(kk + M) % N] ^ (y >> 1) ^ mag(y);
        }
        self.mti = 0;
    }

    /// `genrand_int32`: the next tempered 32-bit output.
    pub fn next_u32(&mut self) -> u32 {
        if self.mti >= N {
            self.twist();
        }
        let mut y = self.mt[self.mti];
        self.mti += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^= y >> 18;
        y
    }

    /// MATLAB `rand`: `(a·2^26 + b) / 2^53` with a = u32 >> 5, b = u32 >> 6, in (0, 1).
    pub fn rand(&mut self) -> f64 {
        let a = (self.next_u32() >> 5) as f64;
        let b = (self.next_u32() >> 6) as f64;
        (a * 67_108_864.0 + b) / 9_007_199_254_740_992.0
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

/// The initial-condition generators of SPEC §10, by name; r1, r2, … are successive `rand`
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

    #[test]
    fn long_streams_cross_the_twist_boundary() {
        let mut r = MatlabRng::new(7);
        let v: Vec<f64> = (0..2000).map(|_| r.rand()).collect();
        assert!(v.iter().all(|&x| x > 0.0 && x < 1.0));
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        assert!((mean - 0.5).abs() < 0.03);
    }
}
