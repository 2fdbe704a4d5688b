//! Normalisation statistics as a distributed run exchanges them: each actor
//! reports the moments of the data it saw since its last report, the learner merges the
//! reports into the run's statistics and broadcasts them with the weights.
//!
//! A report is recovered from the actor's own running statistics by inverting the
//! parallel-moments merge: if `after = merge(before, d)` then `d = after.since(before)`. So the
//! actor steps with SB3's `VecNormalize` unchanged and only the bookkeeping is added. Reports
//! travel as the `NormStats` message; the learner's chunk codec (`soap_proto::chunk`) checks
//! their dimensions and bounds before any is merged.
use super::{RunningMeanStd, VecNormalize};
use serde::{Deserialize, Serialize};

/// Observation and discounted-return moments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NormStats {
    /// Observation moments (obs_dim).
    pub obs: RunningMeanStd,
    /// Discounted-return moments (1).
    pub ret: RunningMeanStd,
}

impl NormStats {
    /// Fresh statistics (SB3's initial count 1e-4, mean 0, var 1).
    pub fn new(obs_dim: usize) -> Self {
        Self {
            obs: RunningMeanStd::new(obs_dim),
            ret: RunningMeanStd::new(1),
        }
    }

    /// The statistics a normaliser holds now.
    pub fn of(norm: &VecNormalize) -> Self {
        Self {
            obs: norm.obs_rms().clone(),
            ret: norm.ret_rms().clone(),
        }
    }

    /// Installs these statistics in a normaliser (its per-env returns stay).
    pub fn install(&self, norm: &mut VecNormalize) {
        norm.set_stats(self.obs.clone(), self.ret.clone());
    }

    /// The moments of the data added since `earlier`; `None` when nothing was added or the
    /// shapes differ.
    pub fn since(&self, earlier: &NormStats) -> Option<NormStats> {
        Some(Self {
            obs: self.obs.since(&earlier.obs)?,
            ret: self.ret.since(&earlier.ret)?,
        })
    }

    /// Merges a report into these statistics.
    pub fn merge(&mut self, report: &NormStats) {
        self.obs.merge(&report.obs);
        self.ret.merge(&report.ret);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn since_inverts_merge() {
        let mut before = NormStats::new(3);
        let batch1: Vec<f64> = (0..30).map(|i| (i as f64 * 0.37).sin() * 4.0 + 1.0).collect();
        before.obs.update(&batch1);
        before.ret.update(&[0.5, -1.5, 2.0]);
        let batch2: Vec<f64> = (0..60).map(|i| (i as f64 * 0.11).cos() * 2.0 - 3.0).collect();
        let mut after = before.clone();
        after.obs.update(&batch2);
        after.ret.update(&[3.0, 4.0]);
        let d = after.since(&before).unwrap();
        let direct = RunningMeanStd::from_batch(3, &batch2);
        assert!((d.obs.count() - 20.0).abs() < 1e-9);
        for (a, b) in d
            .obs
            .mean()
            .iter()
            .zip(direct.mean())
            .chain(d.obs.var().iter().zip(direct.var()))
        {
            assert!((a - b).abs() < 1e-9, "{a} vs {b}");
        }
        let mut merged = before.clone();
        merged.merge(&d);
        for (a, b) in merged.obs.var().iter().zip(after.obs.var()) {
            assert!((a - b).abs() < 1e-9);
        }
        assert!(after.since(&after).is_none(), "nothing added");
    }
}
