//! The whole method from data to gain: training data (§5) → k-means++ centres (§6.3) →
//! lift and fit (§8) → DARE / LQR (§9), with per-stage timings.

use crate::data::{actuated_pairs_in, passive_pairs_in, DataRanges, Pairs};
use crate::fit::{fit_cck, fit_dmdc, Fit, FitMethod, FitOptions};
use crate::kmeans::{kmeans, kmeans_split, Assignment, KMeansConfig, KMeansResult, Split};
use crate::lqr::{dlqr, paper_q_diag, LqrError, LqrSolution, PAPER_R};
use crate::model::{rows_of, Diagnostics, Model, TrainingSettings, FORMAT};
use crate::observables::{Kernel, Observables};
use crate::plant::{Integrator, Params, Scenario, DT};
use crate::rng::MatlabRng;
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

/// The pipeline's stages, for progress reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stage {
    Data,
    Centers,
    Fit,
    Lqr,
}

/// Milliseconds per stage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct StageTimes {
    pub data_ms: f64,
    pub centers_ms: f64,
    pub fit_ms: f64,
    pub lqr_ms: f64,
    pub total_ms: f64,
}

/// A finished retrain.
#[derive(Clone, Debug)]
pub struct Trained {
    pub model: Model,
    pub lqr: LqrSolution,
    pub kmeans: KMeansResult,
    pub times: StageTimes,
    /// What the user should know although the retrain succeeded (observables that vanish on
    /// every sample, re-seeded empty clusters), each with its remedy.
    pub warnings: Vec<String>,
    /// The stages taken over from the previous retrain (all false for [`train`]).
    pub reused: Reused,
}

/// A retrain that stopped, with the stage that stopped it.
#[derive(Clone, Debug, PartialEq)]
pub enum TrainError {
    Config(String),
    Centers(String),
    Fit(String),
    /// The model was identified but has no stabilizing LQR gain.
    Lqr(LqrError),
    /// The setting needs more memory than there is ([`crate::memory`]).
    Memory(String),
    /// A newer request made this retrain stale and it stopped ([`crate::cancel`]).
    Cancelled,
}

impl TrainError {
    /// A stage's error: [`TrainError::Cancelled`] where the stage stopped for a cancellation
    /// (a stage that fails after a check found its request cancelled: see [`crate::cancel`]).
    fn of_stage(stage: fn(String) -> TrainError, e: String) -> TrainError {
        if crate::cancel::stopped() { TrainError::Cancelled } else { stage(e) }
    }
}

impl std::fmt::Display for TrainError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrainError::Config(s) => write!(f, "invalid setting: {s}"),
            TrainError::Centers(s) => write!(f, "centres: {s}"),
            TrainError::Fit(s) => write!(f, "fit: {s}"),
            TrainError::Lqr(e) => write!(f, "{e}"),
            TrainError::Memory(s) => f.write_str(s),
            TrainError::Cancelled => write!(f, "{}", crate::cancel::Cancelled),
        }
    }
}
impl std::error::Error for TrainError {}

impl From<crate::cancel::Cancelled> for TrainError {
    fn from(_: crate::cancel::Cancelled) -> TrainError {
        TrainError::Cancelled
    }
}

/// Training data of a configuration (stage 1).
pub fn training_data(cfg: &TrainConfig, rng: &mut MatlabRng) -> Pairs {
    training_data_in(cfg, rng, Pairs::default()).unwrap_or_else(|e| panic!("{e}"))
}

/// [`training_data`] written into the buffers of earlier pairs (see [`passive_pairs_in`]); an
/// error where the memory is not there.
pub fn training_data_in(cfg: &TrainConfig, rng: &mut MatlabRng, buf: Pairs) -> Result<Pairs, String> {
    match cfg.method {
        FitMethod::Cck => passive_pairs_in(&cfg.params, cfg.integrator, DT, &cfg.ranges, cfg.samples, rng, buf),
        FitMethod::Dmdc => actuated_pairs_in(&cfg.params, cfg.integrator, DT, &cfg.ranges, cfg.u_range, cfg.samples, rng, buf),
    }
}

/// Centres by k-means++ on the clustering samples, restricted to the RBF input (stage 2).
pub fn centers(
    cfg: &TrainConfig,
    pairs: &Pairs,
    rng: &mut MatlabRng,
    assignment: Assignment,
) -> Result<KMeansResult, String> {
    centers_with(cfg, pairs, rng, assignment, None)
}

/// [`centers`], with the Lloyd passes split over two workers when `split` is given
/// ([`crate::kmeans::kmeans_split`]; the same centres bit for bit, or an error when the other
/// side fails).
pub fn centers_with(
    cfg: &TrainConfig,
    pairs: &Pairs,
    rng: &mut MatlabRng,
    assignment: Assignment,
    split: Option<&mut Split>,
) -> Result<KMeansResult, String> {
    let src = match cfg.centers_from {
        CentersFrom::NextStates => &pairs.x_tp1,
        CentersFrom::States => &pairs.x_t,
    };
    let src = if cfg.kmeans_sample > 0 && cfg.kmeans_sample < src.len() { &src[..cfg.kmeans_sample] } else { &src[..] };
    let skip = usize::from(cfg.nox);
    let d = 5 - skip;
    let scale = state_scale(cfg, pairs);
    // The states are rows already: cluster them in place unless a coordinate is dropped or
    // scaled (a copy of 50 000 states costs more in page faults than in copying).
    let flat: std::borrow::Cow<[f64]> = if skip == 0 && scale.is_empty() {
        src.as_flattened().into()
    } else {
        let mut flat = crate::memory::try_vec(src.len() * d, "the samples to cluster")?;
        for z in src {
            flat.extend_from_slice(&z[skip..]);
        }
        if !scale.is_empty() {
            for row in flat.chunks_exact_mut(d) {
                row.iter_mut().zip(&scale).for_each(|(v, s)| *v /= s);
            }
        }
        flat.into()
    };
    let kcfg = KMeansConfig { k: cfg.observables, max_iter: cfg.kmeans_max_iter, assignment };
    match split {
        Some(split) => kmeans_split(&flat, d, &kcfg, rng, split),
        None => kmeans(&flat, d, &kcfg, rng),
    }
}

/// The per-coordinate scale of the RBF input when `cfg.scale_states` is set: the standard
/// deviation of each coordinate over the clustering samples (empty otherwise). A coordinate
/// that does not vary (σ = 0) keeps scale 1.
pub fn state_scale(cfg: &TrainConfig, pairs: &Pairs) -> Vec<f64> {
    if !cfg.scale_states {
        return Vec::new();
    }
    let src = match cfg.centers_from {
        CentersFrom::NextStates => &pairs.x_tp1,
        CentersFrom::States => &pairs.x_t,
    };
    let src = if cfg.kmeans_sample > 0 && cfg.kmeans_sample < src.len() { &src[..cfg.kmeans_sample] } else { &src[..] };
    let skip = usize::from(cfg.nox);
    let n = src.len() as f64;
    (skip..5)
        .map(|j| {
            let mean = src.iter().map(|z| z[j]).sum::<f64>() / n;
            let var = src.iter().map(|z| (z[j] - mean) * (z[j] - mean)).sum::<f64>() / n;
            let sd = var.sqrt();
            if sd.is_finite() && sd > 0.0 { sd } else { 1.0 }
        })
        .collect()
}

/// Observables that are 0 on every sample (their exponential underflows: ε is too small for
/// the data), each with the smallest radial argument over the samples. Stops at the first
/// samples in the usual case, where every observable is positive somewhere.
pub fn vanishing_observables(obs: &Observables, pairs: &Pairs) -> Vec<(usize, f64)> {
    let m = obs.m();
    let mut seen = vec![false; m];
    let mut left = m;
    let mut psi = vec![0.0; obs.lifted_dim()];
    for z in &pairs.x_t {
        obs.lift_into(z, &mut psi);
        for (s, g) in seen.iter_mut().zip(&psi[crate::observables::N_STATE..]) {
            if !*s && *g != 0.0 {
                *s = true;
                left -= 1;
            }
        }
        if left == 0 {
            return Vec::new();
        }
    }
    (0..m)
        .filter(|&i| !seen[i])
        .map(|i| (i, pairs.x_t.iter().map(|z| obs.radial_arg(z, i)).fold(f64::INFINITY, f64::min)))
        .collect()
}

/// The named error or warning for observables that vanish on the data, with the remedy: the
/// smallest ε at which the nearest sample gives g = e^(−700) instead of an underflow.
fn vanishing_message(cfg: &TrainConfig, obs: &Observables, vanish: &[(usize, f64)]) -> String {
    let need = vanish.iter().map(|&(_, r)| (r / 700.0).sqrt()).fold(0.0, f64::max);
    let which: Vec<String> = vanish.iter().take(8).map(|(i, _)| (i + 1).to_string()).collect();
    format!(
        "{} of the M = {} observables ({}{}) are 0 on all {} samples: ε = {} is so small that exp(−r/ε²) underflows          for every sample; use ε ≥ {:.3} (the paper uses 1.1 to 6) or fewer observables",
        vanish.len(),
        obs.m(),
        if vanish.len() == obs.m() { "all".to_string() } else { format!("number {}", which.join(", ")) },
        if vanish.len() > 8 { ", …" } else { "" },
        cfg.samples,
        short_num(cfg.dilation),
        need
    )
}

/// A number as a person would write it: plain in 1e-4 … 1e6, in exponent form outside.
pub fn short_num(v: f64) -> String {
    if v != 0.0 && !(1e-4..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// Fits the model for given observables (stage 3).
pub fn identify(cfg: &TrainConfig, obs: &Observables, pairs: &Pairs) -> Result<Fit, String> {
    match cfg.method {
        FitMethod::Cck => fit_cck(obs, pairs, cfg.params.tau, DT, &cfg.fit),
        FitMethod::Dmdc => fit_dmdc(obs, pairs, DT, &cfg.fit),
    }
}

/// What a retrain may take over from the previous one, so that a slider that only changes the
/// observables or the fit does not redo the stages before them: the training data (kept while
/// the plant, the data ranges, N, the seed and the method stay) and the centres (kept while M
/// and the clustering settings stay too). Moving ε, the kernel, the ridge or the centring
/// then costs the fit and the DARE only. The reused stages are exactly what a fresh run
/// computes (the same settings give the same bits), so the model is the same either way
/// (`tests/pipeline.rs`).
#[derive(Clone, Default)]
pub struct Reuse {
    data: Option<(TrainConfig, Pairs, MatlabRng)>,
    centers: Option<(TrainConfig, KMeansResult)>,
    /// The buffers of data let go (their values mean nothing), for the next data to fill.
    spare: Option<Pairs>,
}

impl Reuse {
    /// The settings the training data depend on (everything else set to fixed values).
    fn data_key(cfg: &TrainConfig) -> TrainConfig {
        let mut k = Self::centers_key(cfg);
        k.observables = 0;
        k.nox = false;
        k.kmeans_max_iter = 0;
        k.kmeans_sample = 0;
        k.centers_from = CentersFrom::NextStates;
        k.scale_states = false;
        k
    }

    /// The settings the centres depend on.
    fn centers_key(cfg: &TrainConfig) -> TrainConfig {
        let mut k = cfg.clone();
        k.dilation = 1.0;
        k.kernel = Kernel::Authors;
        k.fit = FitOptions::default();
        k.centered = false;
        k
    }

    /// Forgets everything. The training data's buffers stay for the next data to fill (in
    /// wasm freed memory is never given back anyway).
    pub fn clear(&mut self) {
        let spare = self.take_buffers();
        *self = Reuse { spare, ..Reuse::default() };
    }

    /// The buffers of the kept data, or of data let go before.
    fn take_buffers(&mut self) -> Option<Pairs> {
        self.data.take().map(|(_, p, _)| p).or_else(|| self.spare.take())
    }

    /// Makes sure the kept data are those of `cfg` (generating them, or for a new T alone
    /// recomputing their filter row, and forgetting the centres, when they are not); true when
    /// they were kept as they were.
    /// An error where the memory for the data is not there (the old data are gone then).
    pub fn ensure_data(&mut self, cfg: &TrainConfig) -> Result<bool, String> {
        let data_key = Reuse::data_key(cfg);
        if self.data.as_ref().is_some_and(|(k, _, _)| *k == data_key) {
            return Ok(true);
        }
        self.centers = None;
        // A new T alone (the slider the paper is about): the kept draws and plant steps stand,
        // and only the filter row of the next states is recomputed (`data::refilter`).
        if let Some((k, pairs, _)) = self.data.as_mut() {
            let mut same_but_tau = k.clone();
            same_but_tau.params.tau = cfg.params.tau;
            if same_but_tau == data_key && crate::data::refilter(pairs, &cfg.params, cfg.integrator, DT).is_some() {
                *k = data_key;
                return Ok(false);
            }
        }
        // The old data's buffers take the new data (never two data sets at once).
        let buf = self.take_buffers().unwrap_or_default();
        let mut rng = MatlabRng::new(cfg.seed);
        let pairs = training_data_in(cfg, &mut rng, buf)?;
        self.data = Some((data_key, pairs, rng));
        Ok(false)
    }

    /// Whether a retrain of `cfg` would take over the kept centres (no k-means to run).
    pub fn keeps_centers(&self, cfg: &TrainConfig) -> bool {
        let data_key = Reuse::data_key(cfg);
        self.data.as_ref().is_some_and(|(k, _, _)| *k == data_key)
            && self.centers.as_ref().is_some_and(|(k, _)| *k == Reuse::centers_key(cfg))
    }

    /// The other side of a split clustering ([`prepare_split`] runs side 0): makes sure the
    /// data are those of `cfg`, then runs side `split.side` of their k-means. The centres are
    /// not kept (side 0's retrain owns them).
    pub fn cluster_side(&mut self, cfg: &TrainConfig, split: &mut Split) -> Result<KMeansResult, String> {
        cfg.validate()?;
        self.ensure_data(cfg)?;
        let Some((_, pairs, rng_after_data)) = self.data.as_ref() else { unreachable!() };
        centers_with(cfg, pairs, &mut rng_after_data.clone(), Assignment::Hamerly, Some(split))
    }

    /// The kept training data.
    pub fn pairs(&self) -> Option<&Pairs> {
        self.data.as_ref().map(|(_, p, _)| p)
    }
}

/// Which stages a retrain took over from the previous one ([`Reuse`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Reused {
    pub data: bool,
    pub centers: bool,
}

/// Runs the whole pipeline. `clock` returns milliseconds (any origin) for the stage timings;
/// `progress` is told when each stage starts.
pub fn train(
    cfg: &TrainConfig,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(Stage),
) -> Result<Trained, TrainError> {
    train_reusing(cfg, &mut Reuse::default(), clock, progress)
}

/// [`train`], taking over the data and centres from `reuse` where the settings allow, and
/// leaving this run's there for the next.
pub fn train_reusing(
    cfg: &TrainConfig,
    reuse: &mut Reuse,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(Stage),
) -> Result<Trained, TrainError> {
    let prep = prepare_reusing(cfg, reuse, clock, progress)?;
    let pairs = reuse.pairs().expect("prepare_reusing keeps the data");
    let qr = crate::fit::accumulate(&prep.obs, pairs, cfg.method == FitMethod::Dmdc);
    finish(cfg, prep, pairs, qr, clock, progress)
}

/// A retrain up to its fit ([`prepare_reusing`]): the observables on the kept data, the
/// centres, the warnings so far and the stage clock readings. [`finish`] fits and solves.
pub struct Prepared {
    pub obs: Observables,
    pub kmeans: KMeansResult,
    pub reused: Reused,
    /// A k-means split over two workers ([`prepare_split`]): Some(Ok) when it ran split,
    /// Some(Err(why)) when it failed and ran here alone; None without a split (or no k-means).
    pub kmeans_split: Option<Result<(), String>>,
    warnings: Vec<String>,
    scale: Vec<f64>,
    /// Clock readings at the start of the data, the centres and the fit.
    t: [f64; 3],
}

/// Stages 1–2 of [`train_reusing`] (data and centres, taken over from `reuse` where the
/// settings allow) and the observables; the data stay in `reuse` ([`Reuse::pairs`]). The fit's
/// regression ([`crate::fit::accumulate`], or its chunks split over workers and merged in order
/// with [`crate::fit::merge_parts`]) then goes to [`finish`].
pub fn prepare_reusing(
    cfg: &TrainConfig,
    reuse: &mut Reuse,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(Stage),
) -> Result<Prepared, TrainError> {
    prepare_split(cfg, reuse, clock, progress, None)
}

/// [`prepare_reusing`], with its k-means (when it runs one) split over two workers as side 0
/// of `split` ([`Reuse::cluster_side`] runs side 1 on the other worker). If the split fails
/// (the other side is gone, slow or out of step) the k-means runs again here alone, which gives
/// the same centres; [`Prepared::kmeans_split`] says which happened.
pub fn prepare_split(
    cfg: &TrainConfig,
    reuse: &mut Reuse,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(Stage),
    mut split: Option<&mut Split>,
) -> Result<Prepared, TrainError> {
    cfg.validate().map_err(TrainError::Config)?;
    check_memory(cfg).map_err(TrainError::Memory)?;
    let t0 = clock();
    progress(Stage::Data);
    let mut reused = Reused { data: reuse.ensure_data(cfg).map_err(TrainError::Memory)?, centers: false };
    let Some((_, pairs, rng_after_data)) = reuse.data.as_ref() else { unreachable!() };
    let t1 = clock();
    progress(Stage::Centers);
    crate::cancel::check()?;
    let centers_key = Reuse::centers_key(cfg);
    let mut kmeans_split = None;
    let km = match &reuse.centers {
        Some((k, km)) if *k == centers_key => {
            reused.centers = true;
            km.clone()
        }
        _ => {
            let km = match split.as_mut() {
                Some(split) => match centers_with(cfg, pairs, &mut rng_after_data.clone(), Assignment::Hamerly, Some(split)) {
                    Ok(km) => {
                        kmeans_split = Some(Ok(()));
                        km
                    }
                    Err(_) if crate::cancel::stopped() => return Err(TrainError::Cancelled),
                    Err(e) => {
                        // Alone: a real error of the data comes back the same; a failed
                        // split leaves the one-worker centres.
                        kmeans_split = Some(Err(e));
                        centers(cfg, pairs, &mut rng_after_data.clone(), Assignment::Hamerly).map_err(|e| TrainError::of_stage(TrainError::Centers, e))?
                    }
                },
                None => centers(cfg, pairs, &mut rng_after_data.clone(), Assignment::Hamerly).map_err(|e| TrainError::of_stage(TrainError::Centers, e))?,
            };
            reuse.centers = Some((centers_key, km.clone()));
            km
        }
    };
    let (obs, scale) = observables_for(cfg, pairs, &km)?;
    let mut warnings = Vec::new();
    let vanish = vanishing_observables(&obs, pairs);
    if !vanish.is_empty() {
        let msg = vanishing_message(cfg, &obs, &vanish);
        if vanish.len() == obs.m() {
            return Err(TrainError::Fit(msg));
        }
        warnings.push(msg);
    }
    if km.reseeds > 0 {
        warnings.push(format!(
            "k-means found {} empty cluster(s) and re-seeded each with the sample farthest from its centroid \
             (MATLAB's default); if this recurs, use fewer observables or another seed",
            km.reseeds
        ));
    }
    crate::fit::check_data(&obs, pairs, cfg.method == FitMethod::Dmdc).map_err(TrainError::Fit)?;
    let t2 = clock();
    progress(Stage::Fit);
    crate::cancel::check()?;
    Ok(Prepared { obs, kmeans: km, reused, kmeans_split, warnings, scale, t: [t0, t1, t2] })
}

/// Whether a retrain of `cfg` fits in the memory budget ([`crate::memory::budget`]); the
/// message names the need, the budget and the largest N (or M) that fits.
pub fn check_memory(cfg: &TrainConfig) -> Result<(), String> {
    use crate::memory::{grouped, largest_fitting, retrain};
    let threads = crate::par::threads();
    let budget = crate::memory::budget();
    let need = retrain(cfg, threads);
    if need.bytes <= budget.bytes {
        return Ok(());
    }
    let what = format!("N = {} samples with M = {}", grouped(cfg.samples as u64), cfg.observables);
    let fewer_n = largest_fitting(&budget, cfg.observables + 5, cfg.samples, |n| retrain(&TrainConfig { samples: n, ..cfg.clone() }, threads).bytes);
    let fewer_m = largest_fitting(&budget, 1, cfg.observables, |m| retrain(&TrainConfig { observables: m, ..cfg.clone() }, threads).bytes);
    // Name the knob that helps: N where the samples dominate, M where the lifted dimension does.
    let by_n = fewer_n.filter(|&n| n * 2 >= cfg.samples / 1000 || fewer_m.is_none());
    let remedies = [
        by_n.map_or(String::new(), |n| format!("use at most N = {}", grouped(n as u64))),
        match (by_n, fewer_m) {
            (None, None) => "use fewer samples N and fewer observables M".into(),
            (_, Some(m)) if by_n.is_none() || need.per_sample == 0 => format!("use at most M = {m} observables"),
            _ => String::new(),
        },
        if cfg.kmeans_sample == 0 {
            if budget.cli { "cluster a subsample (--kmeans-sample)".into() } else { "cluster a subsample (k-means on the first … samples)".into() }
        } else {
            String::new()
        },
        if budget.cli { "--max-memory where more memory is free".into() } else { String::new() },
    ];
    crate::memory::check(&what, &need, &budget, &remedies)
}

/// The observables of a retrain from its centres (and, with `scale_states`, the data's
/// spread), with the state scale used.
pub fn observables_for(cfg: &TrainConfig, pairs: &Pairs, km: &KMeansResult) -> Result<(Observables, Vec<f64>), TrainError> {
    let scale = state_scale(cfg, pairs);
    let mut obs = Observables::new(cfg.kernel, cfg.dilation, cfg.nox, &km.rows()).map_err(TrainError::Centers)?;
    if !scale.is_empty() {
        obs = obs.with_scale(&scale).map_err(TrainError::Centers)?;
    }
    Ok((if cfg.centered { obs.centered() } else { obs }, scale))
}

/// Stages 3–4 and the model after [`prepare_reusing`]: the fit from the accumulated regression
/// `qr` of `pairs` (the data `prepare_reusing` left in its `Reuse`), then the DARE.
pub fn finish(
    cfg: &TrainConfig,
    prep: Prepared,
    pairs: &Pairs,
    qr: crate::fit::StreamQr,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(Stage),
) -> Result<Trained, TrainError> {
    let Prepared { obs, kmeans: km, reused, kmeans_split: _, mut warnings, scale, t: [t0, t1, t2] } = prep;
    // A cancelled fit skipped chunks (`crate::fit::accumulate_part`): fewer samples than data.
    if qr.samples != pairs.len() {
        return Err(if crate::cancel::requested() {
            TrainError::Cancelled
        } else {
            TrainError::Fit(format!("the regression holds {} of the {} samples", qr.samples, pairs.len()))
        });
    }
    let clustered = if cfg.kmeans_sample > 0 { cfg.kmeans_sample.min(pairs.len()) } else { pairs.len() };
    let fit = match cfg.method {
        FitMethod::Cck => crate::fit::fit_cck_from(&obs, qr, cfg.params.tau, DT, &cfg.fit),
        FitMethod::Dmdc => crate::fit::fit_dmdc_from(&obs, qr, DT, &cfg.fit),
    }
    .map_err(TrainError::Fit)?;
    if !fit.a.iter().all(|v| v.is_finite()) {
        return Err(TrainError::Fit("the fitted A is not finite".into()));
    }
    if fit.solve.used_pinv {
        warnings.push(format!(
            "the Gram matrix of the lifted data is singular (rank {} of {}): the fit used MATLAB's truncated \
             pseudo-inverse, as the authors' code does; some observables are redundant on these data — use fewer \
             observables, a larger ε or more samples",
            fit.solve.rank,
            obs.lifted_dim() + usize::from(cfg.method == FitMethod::Dmdc)
        ));
    }
    let t3 = clock();
    progress(Stage::Lqr);
    crate::cancel::check()?;
    let n = obs.lifted_dim();
    let q_diag = paper_q_diag(n);
    let q = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&q_diag));
    let r = nalgebra::DMatrix::from_element(1, 1, PAPER_R);
    let lqr = dlqr(&fit.a, &fit.b, &q, &r).map_err(TrainError::Lqr)?;
    let t4 = clock();
    let model = Model {
        format: FORMAT.into(),
        method: cfg.method,
        scenario: Some(cfg.scenario),
        tau: cfg.params.tau,
        dt: DT,
        kernel: cfg.kernel,
        epsilon: cfg.dilation,
        nox: cfg.nox,
        centered: cfg.centered,
        state_scale: scale,
        centers: km.rows(),
        a: rows_of(&fit.a),
        b: fit.b.iter().copied().collect(),
        k: lqr.k.iter().copied().collect(),
        q_diag,
        r: PAPER_R,
        training: Some(TrainingSettings {
            samples: cfg.samples,
            seed: cfg.seed as u64,
            ranges: cfg.ranges.0,
            u_range: (cfg.method == FitMethod::Dmdc).then_some(cfg.u_range),
            kmeans_max_iter: cfg.kmeans_max_iter,
            kmeans_samples: clustered,
            kmeans_iterations: km.iterations,
            centers_from: match cfg.centers_from {
                CentersFrom::NextStates => "next-states".into(),
                CentersFrom::States => "states".into(),
            },
        }),
        diagnostics: Some(Diagnostics {
            gram_condition: fit
                .solve
                .condition
                .is_finite()
                .then_some(fit.solve.condition),
            used_pinv: fit.solve.used_pinv,
            rank: fit.solve.rank,
            dare_residual: lqr.residual,
            closed_loop_radius: lqr.closed_loop_radius,
        }),
        source: None,
    };
    Ok(Trained {
        model,
        lqr,
        kmeans: km,
        warnings,
        reused,
        times: StageTimes {
            data_ms: t1 - t0,
            centers_ms: t2 - t1,
            fit_ms: t3 - t2,
            lqr_ms: t4 - t3,
            total_ms: t4 - t0,
        },
    })
}

/// A millisecond clock for native callers (wasm callers pass `performance.now`).
#[cfg(not(target_arch = "wasm32"))]
pub fn native_clock() -> impl Fn() -> f64 {
    let start = std::time::Instant::now();
    move || start.elapsed().as_secs_f64() * 1e3
}
