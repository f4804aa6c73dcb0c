//! What a retrain gives: the trained model with its stage times and warnings, or the stage
//! that stopped it.

use crate::kmeans::KMeansResult;
use crate::lqr::{LqrError, LqrSolution};
use crate::model::Model;
use serde::Serialize;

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
    pub(super) fn of_stage(stage: fn(String) -> TrainError, e: String) -> TrainError {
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

/// Which stages a retrain took over from the previous one ([`Reuse`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Reused {
    pub data: bool,
    pub centers: bool,
}
