//! Model files: the project's own JSON format (serde) and the authors' saved models
//! (`reference/models/*.json`, converted from their `.mat` files), loaded as they are.

use crate::fit::FitMethod;
use crate::observables::{Kernel, Observables, N_STATE};
use crate::plant::{Scenario, DT};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Format tag written into every model file of the project.
pub const FORMAT: &str = "cck-lab-model/1";

/// How a model was trained, so that the file says how to make it again.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingSettings {
    pub samples: usize,
    pub seed: u64,
    /// Data ranges (lo, hi) of x, θ, ẋ, θ̇, F.
    pub ranges: [(f64, f64); 5],
    /// Command range of the actuated (DMDc) pairs.
    pub u_range: Option<(f64, f64)>,
    pub kmeans_max_iter: usize,
    /// Samples clustered (all of them unless a subsample was asked for).
    #[serde(default)]
    pub kmeans_samples: usize,
    pub kmeans_iterations: usize,
    /// Which samples the centres were clustered on ("next-states" as the authors, or "states").
    pub centers_from: String,
}

/// Numbers that describe the fit and the gain.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
pub struct Diagnostics {
    /// Condition number of the Gram matrix Y0·Y0ᵀ that was inverted (None when singular).
    pub gram_condition: Option<f64>,
    /// Whether the truncated pseudo-inverse was used (rank-deficient Gram matrix).
    pub used_pinv: bool,
    /// Rank kept by the pseudo-inverse.
    pub rank: usize,
    /// Relative residual of the Riccati equation at the returned S.
    pub dare_residual: f64,
    /// Spectral radius of A − BK.
    pub closed_loop_radius: f64,
}

/// A Koopman model with everything needed to run it: observables, A, B, the LQR gain K and its
/// weights, the pre-filter T, Δt, the scenario and the training settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Model {
    pub format: String,
    pub method: FitMethod,
    /// Scenario the model was trained on (None when unknown).
    pub scenario: Option<Scenario>,
    /// Pre-filter time constant T (s) the model was built for.
    pub tau: f64,
    pub dt: f64,
    pub kernel: Kernel,
    pub epsilon: f64,
    pub nox: bool,
    /// The centred lift g(v) − g(0) (an option beyond the paper; absent = false).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub centered: bool,
    /// Per-coordinate scale of the RBF input when the states were scaled before clustering and
    /// lifting (an option beyond the paper; absent = the authors' unscaled states). The centres
    /// are then in scaled units.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub state_scale: Vec<f64>,
    pub centers: Vec<Vec<f64>>,
    /// Lifted state matrix A, as rows.
    #[serde(rename = "A")]
    pub a: Vec<Vec<f64>>,
    /// Input column B (length 5 + M).
    #[serde(rename = "B")]
    pub b: Vec<f64>,
    /// LQR gain, u = −K·ψ(z).
    #[serde(rename = "K")]
    pub k: Vec<f64>,
    #[serde(rename = "Q_diag")]
    pub q_diag: Vec<f64>,
    #[serde(rename = "R")]
    pub r: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub training: Option<TrainingSettings>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnostics: Option<Diagnostics>,
    /// Where a converted model came from (the authors' `.mat` path).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
}

/// What went wrong reading a model file.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError(pub String);

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for ModelError {}

fn err<T>(msg: impl Into<String>) -> Result<T, ModelError> {
    Err(ModelError(msg.into()))
}

impl Model {
    /// Reads a model from JSON text: the project's format (`"format": "cck-lab-model/1"`) or the
    /// authors' (recognised by `K_stored`).
    pub fn from_json(text: &str) -> Result<Model, ModelError> {
        let v: Value =
            serde_json::from_str(text).map_err(|e| ModelError(format!("not valid JSON: {e}")))?;
        let Some(obj) = v.as_object() else {
            return err("a model file must be a JSON object");
        };
        let model = if obj.contains_key("K_stored") {
            Self::from_authors(&v)?
        } else if obj
            .get("format")
            .and_then(Value::as_str)
            .is_some_and(|f| f.starts_with("cck-lab-model"))
        {
            serde_json::from_value::<Model>(v)
                .map_err(|e| ModelError(format!("model file: {e}")))?
        } else {
            return err(
                "unknown model format: expected a cck-lab model (\"format\": \"cck-lab-model/1\") \
                        or one of the authors' models (with \"K_stored\")",
            );
        };
        model.validate()?;
        Ok(model)
    }

    /// Converts one of the authors' models. T = Δt / B(5), so the canonical `tau_2` file (which
    /// carries the T = 4 A, docs/method.md §14.5) runs with T = 2 as the paper did. A missing `nox_bool`
    /// (one old file) means 1.
    pub fn from_authors(v: &Value) -> Result<Model, ModelError> {
        let num = |k: &str| -> Result<f64, ModelError> {
            v.get(k)
                .and_then(Value::as_f64)
                .ok_or_else(|| ModelError(format!("authors' model: missing number '{k}'")))
        };
        let vec = |k: &str| -> Result<Vec<f64>, ModelError> {
            let a = v
                .get(k)
                .and_then(Value::as_array)
                .ok_or_else(|| ModelError(format!("authors' model: missing array '{k}'")))?;
            a.iter()
                .map(|x| {
                    x.as_f64().ok_or_else(|| {
                        ModelError(format!("authors' model: '{k}' holds a non-number"))
                    })
                })
                .collect()
        };
        let mat = |k: &str| -> Result<Vec<Vec<f64>>, ModelError> {
            let a = v
                .get(k)
                .and_then(Value::as_array)
                .ok_or_else(|| ModelError(format!("authors' model: missing matrix '{k}'")))?;
            a.iter()
                .map(|row| {
                    row.as_array()
                        .ok_or_else(|| {
                            ModelError(format!("authors' model: '{k}' must be a list of rows"))
                        })?
                        .iter()
                        .map(|x| {
                            x.as_f64().ok_or_else(|| {
                                ModelError(format!("authors' model: '{k}' holds a non-number"))
                            })
                        })
                        .collect()
                })
                .collect()
        };
        let nox = match v.get("nox_bool") {
            None | Some(Value::Null) => true,
            Some(x) => {
                x.as_f64()
                    .ok_or_else(|| ModelError("authors' model: 'nox_bool' must be 0 or 1".into()))?
                    != 0.0
            }
        };
        let b = vec("B")?;
        if b.len() <= 4 || !(b[4].is_finite() && b[4] > 0.0) {
            return err(
                "authors' model: B(5) must be Δt/T > 0 to give the pre-filter time constant",
            );
        }
        let source = v.get("source").and_then(Value::as_str).map(str::to_owned);
        let scenario = source.as_deref().and_then(|s| {
            if s.starts_with("cartpole_tors_walls/") {
                Some(Scenario::WallsSpring)
            } else if s.starts_with("cartpole_walls/") {
                Some(Scenario::Walls)
            } else if s.starts_with("cartpole/") {
                Some(Scenario::Canonical)
            } else {
                None
            }
        });
        let method = if source.as_deref().is_some_and(|s| s.contains("DMDc")) {
            FitMethod::Dmdc
        } else {
            FitMethod::Cck
        };
        Ok(Model {
            format: FORMAT.into(),
            method,
            scenario,
            tau: DT / b[4],
            dt: DT,
            kernel: Kernel::Authors,
            epsilon: num("epsilon")?,
            nox,
            centered: false,
            state_scale: Vec::new(),
            centers: mat("centers")?,
            a: mat("A")?,
            b,
            k: vec("K_stored")?,
            q_diag: vec("Q_diag")?,
            r: num("R")?,
            training: None,
            diagnostics: None,
            source,
        })
    }

    /// Checks dimensions and values; the message says what is wrong and what is allowed.
    pub fn validate(&self) -> Result<(), ModelError> {
        let m = self.centers.len();
        let n = N_STATE + m;
        if m == 0 {
            return err("the model has no centres: at least one observable is needed");
        }
        if !(self.tau.is_finite() && self.tau > 0.0) {
            return err(format!(
                "tau = {} is not allowed: T must be a finite number > 0",
                self.tau
            ));
        }
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return err(format!("dt = {} is not allowed: it must be > 0", self.dt));
        }
        let obs = Observables::new(self.kernel, self.epsilon, self.nox, &self.centers)
            .map_err(ModelError)?;
        if !self.state_scale.is_empty() {
            obs.with_scale(&self.state_scale).map_err(ModelError)?;
        }
        if self.a.len() != n || self.a.iter().any(|r| r.len() != n) {
            return err(format!(
                "A must be {n}×{n} for {m} centres (lifted dimension 5 + M = {n})"
            ));
        }
        for (name, len) in [
            ("B", self.b.len()),
            ("K", self.k.len()),
            ("Q_diag", self.q_diag.len()),
        ] {
            if len != n {
                return err(format!(
                    "{name} has {len} entries; it must have {n} (5 + M with M = {m})"
                ));
            }
        }
        let finite = |xs: &[f64]| xs.iter().all(|x| x.is_finite());
        if !self.a.iter().all(|r| finite(r)) {
            return err("A has a non-finite entry (NaN or infinity)");
        }
        for (name, xs) in [("B", &self.b), ("K", &self.k), ("Q_diag", &self.q_diag)] {
            if !finite(xs) {
                return err(format!("{name} has a non-finite entry (NaN or infinity)"));
            }
        }
        if !(self.r.is_finite() && self.r > 0.0) {
            return err(format!(
                "R = {} is not allowed: it must be a finite number > 0",
                self.r
            ));
        }
        if self.q_diag.iter().any(|&q| q < 0.0) {
            return err("Q_diag must be non-negative");
        }
        Ok(())
    }

    pub fn m(&self) -> usize {
        self.centers.len()
    }

    pub fn lifted_dim(&self) -> usize {
        N_STATE + self.m()
    }

    pub fn observables(&self) -> Observables {
        let mut o = Observables::new(self.kernel, self.epsilon, self.nox, &self.centers)
            .expect("a validated model has valid observables");
        if !self.state_scale.is_empty() {
            o = o.with_scale(&self.state_scale).expect("a validated model has a valid scale");
        }
        if self.centered {
            o.centered()
        } else {
            o
        }
    }

    pub fn a_matrix(&self) -> DMatrix<f64> {
        let n = self.lifted_dim();
        DMatrix::from_fn(n, n, |i, j| self.a[i][j])
    }

    pub fn b_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_column_slice(self.b.len(), 1, &self.b)
    }

    pub fn k_row(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(1, self.k.len(), &self.k)
    }

    pub fn q_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_diagonal(&DVector::from_column_slice(&self.q_diag))
    }

    /// The model as JSON: objects indented, each matrix row and vector on one line.
    pub fn to_json(&self) -> String {
        pretty_json(&serde_json::to_value(self).expect("a model serialises"))
    }
}

/// The memory a trained model takes with lifted dimension n, k centres of d coordinates: its
/// matrices and gain, and its JSON text and value tree when written out.
pub fn bytes(n: u64, k: u64, d: u64) -> u64 {
    let numbers = n.saturating_mul(n).saturating_add(k.saturating_mul(d)).saturating_add(4 * n);
    // Each number: 8 bytes in the matrices, ~25 characters of text, a 32-byte JSON value.
    numbers.saturating_mul(8 * 3 + 25 + 32).saturating_add(n.saturating_mul(128))
}

/// JSON with indented objects and arrays of numbers kept on one line (a 14×14 A stays
/// readable). Numbers print in serde_json's shortest round-trip form.
pub fn pretty_json(v: &Value) -> String {
    let mut out = String::new();
    write_value(v, 0, &mut out);
    out.push('\n');
    out
}

fn write_value(v: &Value, indent: usize, out: &mut String) {
    match v {
        Value::Object(map) if !map.is_empty() => {
            write_block(out, indent, ('{', '}'), map.iter().map(|(k, x)| (Some(k.as_str()), x)).collect())
        }
        Value::Array(items) if items.iter().any(|x| x.is_array() || x.is_object()) => {
            write_block(out, indent, ('[', ']'), items.iter().map(|x| (None, x)).collect())
        }
        other => out.push_str(&other.to_string()),
    }
}

/// An object or array with one entry per line (keys given for objects).
fn write_block(out: &mut String, indent: usize, brackets: (char, char), entries: Vec<(Option<&str>, &Value)>) {
    let pad = |n: usize| "  ".repeat(n);
    out.push(brackets.0);
    out.push('\n');
    let last = entries.len().saturating_sub(1);
    for (i, (key, x)) in entries.into_iter().enumerate() {
        out.push_str(&pad(indent + 1));
        if let Some(k) = key {
            out.push_str(&Value::String(k.to_owned()).to_string());
            out.push_str(": ");
        }
        write_value(x, indent + 1, out);
        if i < last {
            out.push(',');
        }
        out.push('\n');
    }
    out.push_str(&pad(indent));
    out.push(brackets.1);
}

/// Converts a nalgebra matrix to rows.
pub fn rows_of(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}
