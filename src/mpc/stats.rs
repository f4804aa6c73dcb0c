//! What the MPC steps of a run or a batch did: how many needed the QP, how many had to soften
//! the force bound (an infeasible start), how many fell back, and the step times the caller
//! measured, kept in a histogram so that a batch of any size takes constant memory.

use serde::Serialize;

/// How a step's plan was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StepKind {
    /// The unconstrained minimiser met every bound.
    Unconstrained,
    /// The QP with the bounds as given.
    Constrained,
    /// The bounds could not all be met: the force bound was softened by a slack.
    Softened,
    /// The solver failed: the unconstrained plan, clipped to ±u_max.
    Fallback,
}

/// Step times in a histogram of 1 % wide bins from 10⁻⁴ ms to 10⁴ ms (the median to within
/// 1 %), and the exact largest.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveTimes {
    bins: Vec<u64>,
    count: u64,
    max_ms: f64,
}

const LOWEST_MS: f64 = 1e-4;
const DECADES: f64 = 8.0;
/// ln(1.01): each bin is 1 % wider than the last.
const BIN_LOG: f64 = 0.009_950_330_853_168_083;

fn bin_count() -> usize {
    (DECADES * std::f64::consts::LN_10 / BIN_LOG).ceil() as usize + 1
}

impl Default for SolveTimes {
    fn default() -> Self {
        SolveTimes { bins: vec![0; bin_count()], count: 0, max_ms: 0.0 }
    }
}

impl SolveTimes {
    pub fn push(&mut self, ms: f64) {
        let ms = if ms.is_finite() { ms.max(0.0) } else { 0.0 };
        let i = if ms <= LOWEST_MS { 0 } else { (((ms / LOWEST_MS).ln() / BIN_LOG) as usize + 1).min(self.bins.len() - 1) };
        self.bins[i] += 1;
        self.count += 1;
        self.max_ms = self.max_ms.max(ms);
    }

    pub fn merge(&mut self, other: &SolveTimes) {
        self.bins.iter_mut().zip(&other.bins).for_each(|(a, b)| *a += b);
        self.count += other.count;
        self.max_ms = self.max_ms.max(other.max_ms);
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    /// The median step time (the geometric centre of its bin), None without steps.
    pub fn median_ms(&self) -> Option<f64> {
        if self.count == 0 {
            return None;
        }
        let half = self.count.div_ceil(2);
        let mut seen = 0;
        for (i, c) in self.bins.iter().enumerate() {
            seen += c;
            if seen >= half {
                return Some(if i == 0 { LOWEST_MS } else { (LOWEST_MS * ((i as f64 - 0.5) * BIN_LOG).exp()).min(self.max_ms) });
            }
        }
        Some(self.max_ms)
    }

    pub fn max_ms(&self) -> Option<f64> {
        (self.count > 0).then_some(self.max_ms)
    }
}

/// Counts of the MPC steps of a run or a batch (summed over trials, in any order).
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MpcStats {
    /// Steps taken.
    pub steps: u64,
    /// Steps whose unconstrained plan violated a bound, so that the QP was solved.
    pub qp_steps: u64,
    /// Steps whose bounds could not all be met: the force bound was softened by a slack.
    pub infeasible_steps: u64,
    /// Steps where the solver failed and the clipped unconstrained plan was applied.
    pub failed_steps: u64,
    /// The largest slack of a softened step (N).
    pub max_slack: f64,
    #[serde(skip)]
    pub times: SolveTimes,
}

impl MpcStats {
    pub fn add(&mut self, kind: StepKind, slack: f64, ms: f64) {
        self.steps += 1;
        match kind {
            StepKind::Unconstrained => {}
            StepKind::Constrained => self.qp_steps += 1,
            StepKind::Softened => {
                self.qp_steps += 1;
                self.infeasible_steps += 1;
                self.max_slack = self.max_slack.max(slack);
            }
            StepKind::Fallback => {
                self.qp_steps += 1;
                self.failed_steps += 1;
            }
        }
        self.times.push(ms);
    }

    pub fn merge(&mut self, other: &MpcStats) {
        self.steps += other.steps;
        self.qp_steps += other.qp_steps;
        self.infeasible_steps += other.infeasible_steps;
        self.failed_steps += other.failed_steps;
        self.max_slack = self.max_slack.max(other.max_slack);
        self.times.merge(&other.times);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_is_within_one_percent_and_the_max_exact() {
        let mut t = SolveTimes::default();
        for ms in [0.2, 0.3, 0.31, 5.0, 0.29] {
            t.push(ms);
        }
        let m = t.median_ms().unwrap();
        assert!((m - 0.3).abs() <= 0.01 * 0.3, "{m}");
        assert_eq!(t.max_ms(), Some(5.0));
        assert_eq!(SolveTimes::default().median_ms(), None);
    }
}
