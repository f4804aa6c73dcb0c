//! The settings of a retrain: the paper's, and the options beyond it (docs/method.md §15).

use crate::data::DataRanges;
use crate::fit::{FitMethod, FitOptions};
use crate::observables::Kernel;
use crate::plant::{Integrator, Params, Scenario, DT};
use serde::{Deserialize, Serialize};

/// Which samples the centres are clustered on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CentersFrom {
    /// The next states X_tp1, as the authors (docs/method.md §14.14).
    #[default]
    NextStates,
    /// The sampled states X_t (an option).
    States,
}

/// Every setting of a retrain. `TrainConfig::paper` gives the authors' choices.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub scenario: Scenario,
    pub params: Params,
    pub integrator: Integrator,
    /// Number of observables M.
    pub observables: usize,
    /// RBF dilation ε.
    pub dilation: f64,
    pub kernel: Kernel,
    /// `nox_bool`: RBFs without x (the authors: exactly when the walls are off).
    pub nox: bool,
    /// Number of sampled states N (DMDc uses each twice: passive and actuated).
    pub samples: usize,
    pub seed: u32,
    pub method: FitMethod,
    pub ranges: DataRanges,
    /// Command range of the DMDc actuated pairs (the committed tors code: ±5 N, docs/method.md §5.2).
    pub u_range: (f64, f64),
    pub kmeans_max_iter: usize,
    /// Cluster only the first `kmeans_sample` samples (0 = all, as the authors). The pairs are
    /// independent draws, so the first S are a uniform random subsample; centres from 10 000
    /// of 50 000 samples differ from the full-data ones far less than two k-means++ seeds do.
    #[serde(default)]
    pub kmeans_sample: usize,
    pub centers_from: CentersFrom,
    pub fit: FitOptions,
    /// The centred lift g(v) − g(0) (beyond the paper; off by default).
    #[serde(default)]
    pub centered: bool,
    /// Scale the states before clustering and lifting: each RBF input coordinate is divided by
    /// its standard deviation over the clustering samples (beyond the paper; off by default).
    #[serde(default)]
    pub scale_states: bool,
}

impl TrainConfig {
    /// The paper's pipeline for a scenario, T, M, ε, N and seed.
    pub fn paper(
        scenario: Scenario,
        tau: f64,
        observables: usize,
        dilation: f64,
        samples: usize,
        seed: u32,
    ) -> TrainConfig {
        let params = Params::scenario(scenario, tau);
        TrainConfig {
            scenario,
            params,
            integrator: Integrator::Euler,
            observables,
            dilation,
            kernel: Kernel::Authors,
            nox: scenario.nox(),
            samples,
            seed,
            method: FitMethod::Cck,
            ranges: DataRanges::paper(&params),
            u_range: (-5.0, 5.0),
            kmeans_max_iter: 100,
            kmeans_sample: 0,
            centers_from: CentersFrom::NextStates,
            fit: FitOptions::default(),
            centered: false,
            scale_states: false,
        }
    }

    /// Checks the settings; the message says what is wrong and what is allowed.
    pub fn validate(&self) -> Result<(), String> {
        self.params.validate()?;
        if self.params.tau <= DT {
            return Err(format!(
                "T = {} s is not allowed: the pre-filter time constant must be larger than Δt = {DT} s \
                 (at T ≤ Δt the Euler-discretised filter F⁺ = (1 − Δt/T)·F is not a stable low-pass)",
                self.params.tau
            ));
        }
        if self.observables == 0 {
            return Err("M = 0 observables is not allowed: use at least 1".into());
        }
        if !(self.dilation.is_finite() && self.dilation > 0.0) {
            return Err(format!(
                "ε = {} is not allowed: the RBF dilation must be a finite number > 0",
                self.dilation
            ));
        }
        let min_samples = 5 + self.observables;
        if self.samples < min_samples {
            return Err(format!(
                "N = {} samples is not allowed with M = {}: use at least 5 + M = {min_samples} (the paper uses 50 000)",
                self.samples, self.observables
            ));
        }
        self.ranges.validate()?;
        if !(self.u_range.0.is_finite()
            && self.u_range.1.is_finite()
            && self.u_range.0 <= self.u_range.1)
        {
            return Err("the DMDc command range must be finite with lo <= hi".into());
        }
        if !(self.fit.ridge.is_finite() && self.fit.ridge >= 0.0) {
            return Err("the ridge (Tikhonov) weight must be a finite number >= 0".into());
        }
        if self.kmeans_sample > 0 && self.kmeans_sample < self.observables {
            return Err(format!(
                "a k-means subsample of {} cannot hold M = {} centres: use at least M samples (or 0 for all)",
                self.kmeans_sample, self.observables
            ));
        }
        if self.kmeans_max_iter == 0 {
            return Err("k-means needs at least 1 iteration".into());
        }
        Ok(())
    }
}
