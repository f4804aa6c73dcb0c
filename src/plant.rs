//! The true plant: cart-pole with the first-order actuator pre-filter, compliant walls with
//! contact at the pole tip, and an optional torsional spring-damper (docs/method.md §1–§3).
//!
//! State order everywhere: `z = (x, θ, ẋ, θ̇, F)`; θ = 0 is upright and the pole tip sits at
//! `(x − l·sin θ, l·cos θ)`, so θ > 0 tilts the pole toward −x. The plant input is the filtered
//! force F; the command u only enters through the pre-filter `Ḟ = (u − F)/T` (paper eq. 32).

use serde::{Deserialize, Serialize};

/// Simulation and Koopman-model step Δt (s). The authors hard-code 0.01 everywhere (docs/method.md §3).
pub const DT: f64 = 0.01;

/// Plant state `(x, θ, ẋ, θ̇, F)` in (m, rad, m/s, rad/s, N).
pub type State = [f64; 5];

/// The three scenarios of the paper (docs/method.md §1, scenario table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// S1: no walls, no torsional spring (§IV.A, Figs. 4–5).
    Canonical,
    /// S2: compliant walls at ±0.2 m, k_w = 10 N/m (§IV.B).
    Walls,
    /// S3: walls plus torsional spring k_t = 2, damper b_t = 0.05 (§IV.C, Figs. 6–9).
    WallsSpring,
}

impl Scenario {
    pub const ALL: [Scenario; 3] = [Scenario::Canonical, Scenario::Walls, Scenario::WallsSpring];

    pub fn name(self) -> &'static str {
        match self {
            Scenario::Canonical => "canonical",
            Scenario::Walls => "walls",
            Scenario::WallsSpring => "walls-spring",
        }
    }

    /// Whether models for this scenario leave x out of the RBF input (`nox_bool`, docs/method.md §6.2):
    /// the authors set it exactly when the walls are off.
    pub fn nox(self) -> bool {
        matches!(self, Scenario::Canonical)
    }
}

impl std::fmt::Display for Scenario {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "canonical" => Ok(Scenario::Canonical),
            "walls" => Ok(Scenario::Walls),
            "walls-spring" | "tors-walls" => Ok(Scenario::WallsSpring),
            _ => Err(format!(
                "unknown scenario '{s}'; allowed: canonical, walls, walls-spring"
            )),
        }
    }
}

/// Physical parameters, the authors' `p = [m_p, m_c, l, g, k_w, T, x_left, x_right, k_t, b_t]`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Params {
    /// Point mass at the pole end (kg); pole inertia neglected.
    pub m_p: f64,
    /// Cart mass (kg).
    pub m_c: f64,
    /// Pole length (m).
    pub l: f64,
    /// Gravity (m/s²).
    pub g: f64,
    /// Wall stiffness k_w (N/m).
    pub k_w: f64,
    /// Pre-filter time constant T (s), the authors' `tau`.
    pub tau: f64,
    /// Left wall position (m). `x_left == x_right == 0` disables the walls (docs/method.md §14.9).
    pub x_left: f64,
    /// Right wall position (m).
    pub x_right: f64,
    /// Torsional spring k_t (N·m/rad).
    pub k_t: f64,
    /// Torsional damper b_t (N·m·s/rad).
    pub b_t: f64,
}

impl Params {
    /// The paper's parameters for a scenario with pre-filter time constant `tau`.
    pub fn scenario(s: Scenario, tau: f64) -> Params {
        let base = Params {
            m_p: 0.1,
            m_c: 1.0,
            l: 0.5,
            g: 9.81,
            k_w: 10.0,
            tau,
            x_left: 0.0,
            x_right: 0.0,
            k_t: 0.0,
            b_t: 0.0,
        };
        match s {
            Scenario::Canonical => base,
            Scenario::Walls => Params {
                x_left: -0.2,
                x_right: 0.2,
                ..base
            },
            Scenario::WallsSpring => Params {
                x_left: -0.2,
                x_right: 0.2,
                k_t: 2.0,
                b_t: 0.05,
                ..base
            },
        }
    }

    /// The authors' explicit switch: the pair (0, 0) turns contact off.
    pub fn walls_enabled(&self) -> bool {
        !(self.x_left == 0.0 && self.x_right == 0.0)
    }

    /// Checks that the parameters describe a physical plant; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("m_p", self.m_p),
            ("m_c", self.m_c),
            ("l", self.l),
            ("tau (T)", self.tau),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "{name} = {v} is not allowed: it must be a finite number > 0"
                ));
            }
        }
        let nonneg = [
            ("g", self.g),
            ("k_w", self.k_w),
            ("k_t", self.k_t),
            ("b_t", self.b_t),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "{name} = {v} is not allowed: it must be a finite number >= 0"
                ));
            }
        }
        if !(self.x_left.is_finite() && self.x_right.is_finite()) {
            return Err("wall positions must be finite".into());
        }
        if self.walls_enabled() && self.x_left >= self.x_right {
            return Err(format!(
                "walls at x_left = {} and x_right = {} are not allowed: x_left must be < x_right \
                 (or both 0 to disable the walls)",
                self.x_left, self.x_right
            ));
        }
        Ok(())
    }
}

/// Magnitudes of the two wall forces on the pole tip (both ≥ 0). The net horizontal tip
/// force is `f_w = left − right` (paper eq. 27, F_C = max(k_w·s_w, 0)).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Contact {
    pub right: f64,
    pub left: f64,
}

impl Contact {
    pub fn net(&self) -> f64 {
        self.left - self.right
    }
}

/// x-coordinate of the pole tip, where contact is measured (docs/method.md §2, §14.7).
#[inline]
pub fn tip_x(p: &Params, z: &State) -> f64 {
    z[0] - p.l * libm::sin(z[1])
}

/// Wall forces at the pole tip: linear, undamped, one-sided springs; walls of infinite height.
#[inline]
pub fn contact(p: &Params, z: &State) -> Contact {
    contact_with_sin(p, z[0], libm::sin(z[1]))
}

/// The vector field `f(z, u) = (ẋ, θ̇, ẍ, θ̈, (u − F)/T)` (docs/method.md §2), with
/// `H(θ)·(ẍ, θ̈) = (r1, r2)` solved in closed form (H is always invertible).
#[inline]
pub fn vector_field(p: &Params, z: &State, u: f64) -> State {
    let [_, th, xd, thd, f] = *z;
    let (s, c) = libm::sincos(th);
    let fw = contact_with_sin(p, z[0], s).net();
    // Mass matrix H (paper eqs. 33–34).
    let h11 = p.m_c + p.m_p;
    let h12 = -p.m_p * p.l * c;
    let h22 = p.m_p * p.l * p.l;
    // Right-hand side: centrifugal, wall force through J_Pᵀ, traction F; gravity, spring, damper.
    let r1 = -p.m_p * p.l * s * thd * thd + fw + f;
    let r2 = p.m_p * p.g * p.l * s - p.k_t * th - p.b_t * thd - p.l * c * fw;
    let det = h11 * h22 - h12 * h12;
    let xdd = (h22 * r1 - h12 * r2) / det;
    let thdd = (h11 * r2 - h12 * r1) / det;
    [xd, thd, xdd, thdd, (u - f) / p.tau]
}

/// Contact given sin θ (the vector field already has it).
#[inline]
fn contact_with_sin(p: &Params, x: f64, sin_th: f64) -> Contact {
    if !p.walls_enabled() {
        return Contact::default();
    }
    let xt = x - p.l * sin_th;
    if xt < p.x_left {
        Contact {
            right: 0.0,
            left: p.k_w * (p.x_left - xt),
        }
    } else if xt > p.x_right {
        Contact {
            right: p.k_w * (xt - p.x_right),
            left: 0.0,
        }
    } else {
        Contact::default()
    }
}

/// Time integrator of the true plant.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Integrator {
    /// Explicit forward Euler, as the authors did everywhere (docs/method.md §3). Default.
    #[default]
    Euler,
    /// Classical fourth-order Runge–Kutta with u held over the step, for a more accurate plant.
    Rk4,
}

impl std::str::FromStr for Integrator {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "euler" => Ok(Integrator::Euler),
            "rk4" => Ok(Integrator::Rk4),
            _ => Err(format!("unknown integrator '{s}'; allowed: euler, rk4")),
        }
    }
}

/// One step of length `dt` with u held (zero-order hold; u_k changes F_{k+1}, docs/method.md §3).
#[inline(always)]
pub fn step(p: &Params, z: &State, u: f64, dt: f64, integrator: Integrator) -> State {
    match integrator {
        Integrator::Euler => {
            let d = vector_field(p, z, u);
            std::array::from_fn(|i| z[i] + dt * d[i])
        }
        Integrator::Rk4 => {
            let k1 = vector_field(p, z, u);
            let z2: State = std::array::from_fn(|i| z[i] + 0.5 * dt * k1[i]);
            let k2 = vector_field(p, &z2, u);
            let z3: State = std::array::from_fn(|i| z[i] + 0.5 * dt * k2[i]);
            let k3 = vector_field(p, &z3, u);
            let z4: State = std::array::from_fn(|i| z[i] + dt * k3[i]);
            let k4 = vector_field(p, &z4, u);
            std::array::from_fn(|i| z[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]))
        }
    }
}

/// Time of sample k: k/(1/Δt) when 1/Δt is an integer (so t prints as 0.03, not
/// 0.030000000000000002), else k·Δt.
#[inline]
pub fn time(k: usize, dt: f64) -> f64 {
    let inv = 1.0 / dt;
    if (inv - inv.round()).abs() < 1e-9 {
        k as f64 / inv.round()
    } else {
        k as f64 * dt
    }
}

/// The exact discrete pre-filter pole `A_w = 1 − Δt/T` and gain `B_w = Δt/T` (paper eq. 45).
pub fn prefilter_discrete(tau: f64, dt: f64) -> (f64, f64) {
    (1.0 - dt / tau, dt / tau)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passive_filter_step_is_exact() {
        let p = Params::scenario(Scenario::Canonical, 2.0);
        let z = [0.0, 0.1, 0.2, -0.3, 4.0];
        let z1 = step(&p, &z, 0.0, DT, Integrator::Euler);
        assert_eq!(z1[4], (1.0 - DT / 2.0) * 4.0);
        assert_eq!(z1[0], z[0] + DT * z[2]);
    }

    /// The vector field takes sin θ and cos θ from one `libm::sincos`: it must give exactly
    /// the bits of separate `libm::sin` and `libm::cos` (both are fdlibm's kernels after the
    /// same reduction; for 2^-27·√2 ≤ |x| < 2^-26 sincos evaluates the kernel where sin
    /// returns x, and the kernel rounds to x there).
    #[test]
    fn sincos_gives_the_bits_of_sin_and_cos() {
        let check = |x: f64| {
            let (s, c) = libm::sincos(x);
            assert_eq!(s.to_bits(), libm::sin(x).to_bits(), "sin {x:e}");
            assert_eq!(c.to_bits(), libm::cos(x).to_bits(), "cos {x:e}");
        };
        for i in -2_000_000..2_000_000 {
            check(i as f64 * 5e-6);
        }
        // Random bit patterns: every exponent, so huge |x| (Payne–Hanek reduction) and tiny.
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..1_000_000 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            check(f64::from_bits(s));
        }
        // Where sincos and sin branch differently, and the reduction's boundaries.
        let (lo, hi) = (f64::from_bits(0x3e46_a09e_0000_0000), f64::from_bits(0x3e50_0000_0000_0000));
        for i in 0..=100_000 {
            let x = lo + (hi - lo) * i as f64 / 1e5;
            check(x);
            check(-x);
        }
        for k in -1000..1000 {
            let x = k as f64 * std::f64::consts::FRAC_PI_4;
            for d in -4i64..=4 {
                check(f64::from_bits((x.to_bits() as i64 + d) as u64));
            }
        }
        for x in [0.0, -0.0, 5e-324, -5e-324, f64::MIN_POSITIVE, f64::MAX, f64::MIN, f64::INFINITY, f64::NEG_INFINITY] {
            check(x);
        }
        assert!(libm::sincos(f64::NAN).0.is_nan() && libm::sincos(f64::NAN).1.is_nan());
    }

    #[test]
    fn walls_push_the_tip_back() {
        let p = Params::scenario(Scenario::Walls, 2.0);
        // θ < 0 tilts the tip toward +x; tip at 0.3 − 0.5·sin(−0.2) > 0.2.
        let c = contact(&p, &[0.3, -0.2, 0.0, 0.0, 0.0]);
        assert!(c.right > 0.0 && c.left == 0.0 && c.net() < 0.0);
        let c = contact(&p, &[-0.3, 0.2, 0.0, 0.0, 0.0]);
        assert!(c.left > 0.0 && c.net() > 0.0);
        let off = Params::scenario(Scenario::Canonical, 2.0);
        assert_eq!(contact(&off, &[5.0, 0.0, 0.0, 0.0, 0.0]).net(), 0.0);
    }

    #[test]
    fn rk4_is_closer_to_a_fine_euler_reference_than_euler() {
        let p = Params::scenario(Scenario::WallsSpring, 2.0);
        let z0 = [0.0, 0.3, 0.0, 0.0, 1.0];
        let mut fine = z0;
        for _ in 0..10_000 {
            fine = step(&p, &fine, 0.5, DT / 1000.0, Integrator::Euler);
        }
        let mut e = z0;
        let mut r = z0;
        for _ in 0..10 {
            e = step(&p, &e, 0.5, DT, Integrator::Euler);
            r = step(&p, &r, 0.5, DT, Integrator::Rk4);
        }
        let err = |a: &State| (0..5).map(|i| (a[i] - fine[i]).abs()).fold(0.0, f64::max);
        assert!(
            err(&r) < err(&e) / 10.0,
            "rk4 {} euler {}",
            err(&r),
            err(&e)
        );
    }
}
