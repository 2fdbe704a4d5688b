//! Normalisation statistics as a distributed run exchanges them (DESIGN §7): each actor
//! reports the moments of the data it saw since its last report, the learner merges the
//! reports into the run's statistics and broadcasts them with the weights.
//!
//! A report is recovered from the actor's own running statistics by inverting the
//! parallel-moments merge: if `after = merge(before, d)` then `d = after.since(before)`. So the
//! actor steps with SB3's `VecNormalize` unchanged and only the bookkeeping is added.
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

    /// Checks a report from the network: dimensions, finite moments, non-negative variance, a
    /// positive count of at most `max_count` samples.
    pub fn check_report(&self, max_count: f64) -> Result<(), String> {
        for (name, rms) in [("obs", &self.obs), ("ret", &self.ret)] {
            let c = rms.count();
            if !(c > 0.0 && c <= max_count) {
                return Err(format!("normaliser {name} count {c} is not in (0, {max_count}]"));
            }
            if rms.mean().iter().chain(rms.var()).any(|x| !x.is_finite()) || rms.var().iter().any(|&v| v < 0.0) {
                return Err(format!(
                    "normaliser {name} moments are not finite, non-negative variances"
                ));
            }
        }
        Ok(())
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

    #[test]
    fn reports_are_checked() {
        let mut r = NormStats::new(2);
        r.obs.update(&[1.0, 2.0, 3.0, 4.0]);
        r.ret.update(&[1.0]);
        let d = r.since(&NormStats::new(2)).unwrap();
        d.check_report(10.0).unwrap();
        assert!(d.check_report(1.0).unwrap_err().contains("count"));
    }
}
