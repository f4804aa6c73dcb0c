//! What several commands share: the plant's flags ([`PlantArgs`]) and the parsers of flag
//! values, each refusing a bad value with what is allowed.

use cck_lab::closed_loop::SimConfig;
use cck_lab::fit::FitMethod;
use cck_lab::observables::Kernel;
use cck_lab::pipeline::CentersFrom;
use cck_lab::plant::{Integrator, Params, Scenario, State, DT};
use cck_lab::rng::IcGenerator;
use clap::Args;

/// Plant parameters; defaults are the paper's for the chosen scenario.
#[derive(Args, Clone)]
pub struct PlantArgs {
    /// Scenario: canonical, walls, walls-spring.
    #[arg(long, value_parser = parse_scenario)]
    pub scenario: Scenario,
    /// Pre-filter time constant T in seconds (> Δt = 0.01).
    #[arg(long, value_parser = parse_tau)]
    pub tau: f64,
    /// Integrator of the true plant: euler (the authors') or rk4.
    #[arg(long, default_value = "euler", value_parser = parse_integrator)]
    pub integrator: Integrator,
    /// Wall positions LEFT,RIGHT in m (0,0 disables the walls).
    #[arg(long, value_name = "LEFT,RIGHT", allow_hyphen_values = true, value_parser = parse_pair)]
    pub walls: Option<(f64, f64)>,
    /// Wall stiffness k_w in N/m.
    #[arg(long, value_parser = parse_nonneg)]
    pub k_wall: Option<f64>,
    /// Torsional spring k_t in N·m/rad.
    #[arg(long, value_parser = parse_nonneg)]
    pub k_t: Option<f64>,
    /// Torsional damper b_t in N·m·s/rad.
    #[arg(long, value_parser = parse_nonneg)]
    pub b_t: Option<f64>,
    /// Tip mass m_p in kg.
    #[arg(long, value_parser = parse_pos)]
    pub m_pole: Option<f64>,
    /// Cart mass m_c in kg.
    #[arg(long, value_parser = parse_pos)]
    pub m_cart: Option<f64>,
    /// Pole length l in m.
    #[arg(long, value_parser = parse_pos)]
    pub length: Option<f64>,
    /// Gravity g in m/s².
    #[arg(long, value_parser = parse_nonneg)]
    pub gravity: Option<f64>,
}

impl PlantArgs {
    pub fn params(&self) -> Result<Params, String> {
        let mut p = Params::scenario(self.scenario, self.tau);
        if let Some((l, r)) = self.walls {
            p.x_left = l;
            p.x_right = r;
        }
        macro_rules! set {
            ($f:ident, $v:expr) => {
                if let Some(v) = $v {
                    p.$f = v;
                }
            };
        }
        set!(k_w, self.k_wall);
        set!(k_t, self.k_t);
        set!(b_t, self.b_t);
        set!(m_p, self.m_pole);
        set!(m_c, self.m_cart);
        set!(l, self.length);
        set!(g, self.gravity);
        p.validate()?;
        Ok(p)
    }

    /// The simulation of `steps` samples on this plant.
    pub fn sim_config(&self, steps: usize) -> Result<SimConfig, String> {
        Ok(SimConfig { params: self.params()?, integrator: self.integrator, dt: DT, steps })
    }
}

pub fn parse_scenario(s: &str) -> Result<Scenario, String> {
    s.parse()
}
pub fn parse_integrator(s: &str) -> Result<Integrator, String> {
    s.parse()
}
pub fn parse_ics(s: &str) -> Result<IcGenerator, String> {
    s.parse()
}
pub fn parse_method(s: &str) -> Result<FitMethod, String> {
    s.parse()
}
pub fn parse_kernel(s: &str) -> Result<Kernel, String> {
    s.parse()
}
pub fn parse_centers_from(s: &str) -> Result<CentersFrom, String> {
    match s {
        "next-states" => Ok(CentersFrom::NextStates),
        "states" => Ok(CentersFrom::States),
        _ => Err(format!("'{s}' is not allowed; use next-states or states")),
    }
}
pub fn parse_num(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number"))?;
    if !v.is_finite() {
        return Err(format!("'{s}' is not finite; a finite number is required"));
    }
    Ok(v)
}
pub fn parse_pos(s: &str) -> Result<f64, String> {
    let v = parse_num(s)?;
    if v <= 0.0 {
        return Err(format!("{v} is not allowed: it must be > 0"));
    }
    Ok(v)
}
pub fn parse_nonneg(s: &str) -> Result<f64, String> {
    let v = parse_num(s)?;
    if v < 0.0 {
        return Err(format!("{v} is not allowed: it must be >= 0"));
    }
    Ok(v)
}
pub fn parse_tau(s: &str) -> Result<f64, String> {
    let v = parse_num(s)?;
    if v <= DT {
        return Err(format!(
            "T = {v} s is not allowed: the pre-filter time constant must be > Δt = {DT} s (at T ≤ Δt the Euler filter is unstable)"
        ));
    }
    Ok(v)
}
pub fn parse_count(s: &str) -> Result<usize, String> {
    let v: usize = s.trim().parse().map_err(|_| format!("'{s}' is not a whole number"))?;
    if v == 0 {
        return Err("0 is not allowed: it must be at least 1".into());
    }
    Ok(v)
}
pub fn parse_steps(s: &str) -> Result<usize, String> {
    let v = parse_count(s)?;
    if v > 100_000_000 {
        return Err(format!("{v} samples is not allowed: at most 100000000"));
    }
    Ok(v)
}
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("'{s}' is not a shard; use i/n with 0 <= i < n, e.g. 0/4");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}
pub fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 2 {
        return Err(format!("'{s}' must be two numbers LEFT,RIGHT"));
    }
    Ok((parse_num(v[0])?, parse_num(v[1])?))
}
pub fn parse_state(s: &str) -> Result<State, String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 5 {
        return Err(format!("'{s}' has {} values; the state needs 5: x,theta,xdot,thetadot,F", v.len()));
    }
    let mut z = [0.0; 5];
    for (i, t) in v.iter().enumerate() {
        z[i] = parse_num(t)?;
    }
    Ok(z)
}
