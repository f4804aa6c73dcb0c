//! The native-vs-wasm parity case: one retrain per fit method and one closed-loop run, with
//! every number that the browser tests compare (src/web/tests.rs) against the native core's output
//! recorded in tests/fixtures/web_parity.json (checked current by tests/web_parity.rs).

// Shared by the native test (as `cck_lab`) and the wasm lib tests (as `crate`).
#[cfg(not(target_arch = "wasm32"))]
use cck_lab as lab;
#[cfg(target_arch = "wasm32")]
use crate as lab;
use lab::closed_loop::{closed_loop, Controller, SimConfig};
use lab::fit::FitMethod;
use lab::pipeline::{train, TrainConfig};
use lab::plant::{Integrator, Params, Scenario, DT};
use lab::rng::IcGenerator;
use serde_json::{json, Value};

pub fn compute() -> Value {
    let mut cases = Vec::new();
    for method in [FitMethod::Cck, FitMethod::Dmdc] {
        let mut cfg = TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 4000, 7);
        cfg.method = method;
        let t = train(&cfg, &|| 0.0, &mut |_| {}).unwrap_or_else(|e| panic!("parity retrain: {e}"));
        let m = &t.model;
        let ctrl = Controller::from_model(m);
        let sim = SimConfig {
            params: Params::scenario(Scenario::WallsSpring, m.tau),
            integrator: Integrator::Euler,
            dt: DT,
            steps: 300,
        };
        let z0 = IcGenerator::WallsSpring.generate(3);
        let run = closed_loop(&sim, &ctrl, z0);
        let every: Vec<Value> = (0..run.z.len())
            .step_by(50)
            .map(|k| json!({"k": k, "z": run.z[k].to_vec(), "u": run.u[k]}))
            .collect();
        cases.push(json!({
            "method": format!("{method:?}").to_lowercase(),
            "k": m.k,
            "a_row5": m.a[5],
            "centers0": m.centers[0],
            "kmeans_iterations": t.kmeans.iterations,
            "radius": t.lqr.closed_loop_radius,
            "closed_loop": every,
            "final": run.z[run.z.len() - 1].to_vec(),
        }));
    }
    json!({"what": "walls-spring, T=2, M=9, eps=1.1, N=4000, seed=7; closed loop 300 steps from IC seed 3", "cases": cases})
}

/// Compares two parity records: same structure, numbers within `tol` (relative, with an
/// absolute floor of `tol`). Returns the first difference.
pub fn compare(a: &Value, b: &Value, tol: f64, path: &str) -> Result<(), String> {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() <= tol * x.abs().max(y.abs()).max(1.0) {
                Ok(())
            } else {
                Err(format!("{path}: {x} vs {y}"))
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                return Err(format!("{path}: length {} vs {}", x.len(), y.len()));
            }
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                compare(p, q, tol, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        (Value::Object(x), Value::Object(y)) => {
            for (k, v) in x {
                let w = y.get(k).ok_or(format!("{path}.{k}: missing"))?;
                compare(v, w, tol, &format!("{path}.{k}"))?;
            }
            Ok(())
        }
        _ if a == b => Ok(()),
        _ => Err(format!("{path}: {a} vs {b}")),
    }
}
