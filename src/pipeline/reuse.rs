//! Retrains that take over what the previous one computed: the data and the centres while their
//! settings stay, exactly what a fresh run computes (the same bits, `tests/pipeline.rs`); and a
//! retrain cut around its fit, so that a second worker can lift half of the samples and run half
//! of the k-means.

use crate::data::Pairs;
use crate::fit::{FitMethod, FitOptions};
use crate::kmeans::{KMeansResult, Split};
use crate::observables::Kernel;
use crate::plant::DT;
use crate::rng::MatlabRng;
use super::checks::{check_memory, vanishing_message, vanishing_observables};
use super::config::{CentersFrom, TrainConfig};
use super::outcome::{Reused, Stage, TrainError};
use super::stages::{centers, centers_with, observables_for, training_data_in, Prepared};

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
        centers_with(cfg, pairs, &mut rng_after_data.clone(), Some(split))
    }

    /// The kept training data.
    pub fn pairs(&self) -> Option<&Pairs> {
        self.data.as_ref().map(|(_, p, _)| p)
    }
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
                Some(split) => match centers_with(cfg, pairs, &mut rng_after_data.clone(), Some(split)) {
                    Ok(km) => {
                        kmeans_split = Some(Ok(()));
                        km
                    }
                    Err(_) if crate::cancel::stopped() => return Err(TrainError::Cancelled),
                    Err(e) => {
                        // Alone: a real error of the data comes back the same; a failed
                        // split leaves the one-worker centres.
                        kmeans_split = Some(Err(e));
                        centers(cfg, pairs, &mut rng_after_data.clone()).map_err(|e| TrainError::of_stage(TrainError::Centers, e))?
                    }
                },
                None => centers(cfg, pairs, &mut rng_after_data.clone()).map_err(|e| TrainError::of_stage(TrainError::Centers, e))?,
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
