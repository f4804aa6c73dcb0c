//! The stages of a retrain in order (docs/method.md §5–§9): the training data, the centres
//! and the observables, the fit, the DARE and the model.

use crate::data::{actuated_pairs_in, passive_pairs_in, Pairs};
use crate::fit::{fit_cck, fit_dmdc, Fit, FitMethod};
use crate::kmeans::{kmeans, kmeans_split, KMeansConfig, KMeansResult, Split};
use crate::lqr::{dlqr, paper_q_diag, PAPER_R};
use crate::model::{rows_of, Diagnostics, Model, TrainingSettings, FORMAT};
use crate::observables::Observables;
use crate::plant::DT;
use crate::rng::MatlabRng;
use super::config::{CentersFrom, TrainConfig};
use super::outcome::{Reused, Stage, StageTimes, TrainError, Trained};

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
) -> Result<KMeansResult, String> {
    centers_with(cfg, pairs, rng, None)
}

/// [`centers`], with the Lloyd passes split over two workers when `split` is given
/// ([`crate::kmeans::kmeans_split`]; the same centres bit for bit, or an error when the other
/// side fails).
pub fn centers_with(
    cfg: &TrainConfig,
    pairs: &Pairs,
    rng: &mut MatlabRng,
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
    let kcfg = KMeansConfig { k: cfg.observables, max_iter: cfg.kmeans_max_iter };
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

/// Fits the model for given observables (stage 3).
pub fn identify(cfg: &TrainConfig, obs: &Observables, pairs: &Pairs) -> Result<Fit, String> {
    match cfg.method {
        FitMethod::Cck => fit_cck(obs, pairs, cfg.params.tau, DT, &cfg.fit),
        FitMethod::Dmdc => fit_dmdc(obs, pairs, DT, &cfg.fit),
    }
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

/// A retrain up to its fit ([`prepare_reusing`]): the observables on the kept data, the
/// centres, the warnings so far and the stage clock readings. [`finish`] fits and solves.
pub struct Prepared {
    pub obs: Observables,
    pub kmeans: KMeansResult,
    pub reused: Reused,
    /// A k-means split over two workers ([`prepare_split`]): Some(Ok) when it ran split,
    /// Some(Err(why)) when it failed and ran here alone; None without a split (or no k-means).
    pub kmeans_split: Option<Result<(), String>>,
    pub(super) warnings: Vec<String>,
    pub(super) scale: Vec<f64>,
    /// Clock readings at the start of the data, the centres and the fit.
    pub(super) t: [f64; 3],
}
