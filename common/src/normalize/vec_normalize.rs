//! SB3's `VecNormalize` as state the acting loop drives (it does not wrap the env, so the
//! vector env keeps raw observations and raw episode returns for the statistics).
//!
//! Per vectorised step, in SB3's order (`step_wait`):
//! ```text
//! obs_rms.update(o_{t+1});  o' = normalize(o_{t+1})
//! R ← γ·R + r_t;  ret_rms.update(R);  r' = clip(r_t / sqrt(σ²_R + ε), −10, 10);  R ← 0 where done
//! ```
//! after `obs_rms.update(o_0)` at the first reset. Terminal observations are normalised with
//! the statistics after that step's update, as SB3 does with `terminal_observation`.
use serde::{Deserialize, Serialize};

use super::RunningMeanStd;
use soap_envs::exact_float;

/// SB3's `clip_obs`.
pub const CLIP_OBS: f64 = 10.0;
/// SB3's `clip_reward`.
pub const CLIP_REWARD: f64 = 10.0;
/// SB3's `epsilon` under the square roots.
pub const EPSILON: f64 = 1e-8;

/// Running observation and return statistics plus the per-env discounted returns.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VecNormalize {
    obs_rms: RunningMeanStd,
    ret_rms: RunningMeanStd,
    /// R per env, the discounted return whose spread scales the rewards.
    #[serde(with = "exact_float::f64_vec")]
    returns: Vec<f64>,
    /// Discount of R (rl-zoo passes the agent's γ).
    gamma: f64,
    /// Scratch for widening a batch to f64.
    #[serde(skip)]
    wide: Vec<f64>,
}

/// Equal statistics, returns and discount (the scratch buffer does not count).
impl PartialEq for VecNormalize {
    fn eq(&self, other: &Self) -> bool {
        self.obs_rms == other.obs_rms
            && self.ret_rms == other.ret_rms
            && self.returns == other.returns
            && self.gamma == other.gamma
    }
}

impl VecNormalize {
    /// Fresh statistics for `n_envs` envs of `obs_dim` observations, SB3's defaults
    /// (`norm_obs`, `norm_reward`, clips 10, ε 1e−8) and discount `gamma`.
    pub fn new(obs_dim: usize, n_envs: usize, gamma: f64) -> Self {
        Self {
            obs_rms: RunningMeanStd::new(obs_dim),
            ret_rms: RunningMeanStd::new(1),
            returns: vec![0.0; n_envs],
            gamma,
            wide: Vec::new(),
        }
    }

    /// Observation statistics (what the learner broadcasts and checkpoints).
    pub fn obs_rms(&self) -> &RunningMeanStd {
        &self.obs_rms
    }

    /// Return statistics.
    pub fn ret_rms(&self) -> &RunningMeanStd {
        &self.ret_rms
    }

    /// Replaces both statistics (e.g. with the learner's merged ones); the per-env returns stay.
    pub fn set_stats(&mut self, obs_rms: RunningMeanStd, ret_rms: RunningMeanStd) {
        self.obs_rms = obs_rms;
        self.ret_rms = ret_rms;
    }

    /// SB3's `reset`: the returns restart and the first observations join the statistics.
    pub fn observe_reset(&mut self, obs: &[f32]) {
        self.returns.fill(0.0);
        self.update_obs(obs);
    }

    /// SB3's `step_wait` bookkeeping for one vectorised step: `obs` (E × obs_dim) is what the
    /// envs returned (after auto-reset), `reward` (raw in, normalised out) and `done` per env.
    pub fn observe_step(&mut self, obs: &[f32], reward: &mut [f32], done: &[bool]) {
        self.update_obs(obs);
        for (ret, &r) in self.returns.iter_mut().zip(reward.iter()) {
            *ret = *ret * self.gamma + f64::from(r);
        }
        self.ret_rms.update(&self.returns);
        let scale = (self.ret_rms.var()[0] + EPSILON).sqrt();
        for r in reward.iter_mut() {
            *r = (f64::from(*r) / scale).clamp(-CLIP_REWARD, CLIP_REWARD) as f32;
        }
        for (ret, &d) in self.returns.iter_mut().zip(done) {
            if d {
                *ret = 0.0;
            }
        }
    }

    /// `normalize_obs`: `clip((o − μ) / sqrt(σ² + ε), −10, 10)` per component, rows of
    /// obs_dim, into `out` (resized to match).
    pub fn normalize_obs(&self, obs: &[f32], out: &mut Vec<f32>) {
        let dim = self.obs_rms.dim().max(1);
        out.clear();
        out.extend(obs.chunks_exact(dim).flat_map(|row| {
            row.iter()
                .zip(self.obs_rms.mean())
                .zip(self.obs_rms.var())
                .map(|((&o, &m), &v)| ((f64::from(o) - m) / (v + EPSILON).sqrt()).clamp(-CLIP_OBS, CLIP_OBS) as f32)
        }));
    }

    fn update_obs(&mut self, obs: &[f32]) {
        self.wide.clear();
        self.wide.extend(obs.iter().map(|&o| f64::from(o)));
        self.obs_rms.update(&self.wide);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rewards_are_scaled_by_the_running_std_of_the_discounted_return() {
        let gamma = 0.9;
        let mut norm = VecNormalize::new(1, 2, gamma);
        norm.observe_reset(&[0.0, 0.0]);
        let steps = [
            ([1.0f32, 2.0], [false, false]),
            ([3.0, -1.0], [true, false]),
            ([0.5, 0.5], [false, true]),
        ];
        let mut returns = [0.0f64; 2];
        let mut ret_rms = RunningMeanStd::new(1);
        for (reward, done) in steps {
            let mut out = reward;
            norm.observe_step(&[0.0, 0.0], &mut out, &done);
            for (ret, &r) in returns.iter_mut().zip(&reward) {
                *ret = *ret * gamma + r as f64;
            }
            ret_rms.update(&returns);
            for e in 0..2 {
                let expected = (reward[e] as f64 / (ret_rms.var()[0] + 1e-8).sqrt()).clamp(-10.0, 10.0) as f32;
                assert_eq!(out[e], expected);
                if done[e] {
                    returns[e] = 0.0;
                }
            }
        }
        assert_eq!(norm.ret_rms(), &ret_rms);
    }

    #[test]
    fn observations_are_centred_scaled_and_clipped() {
        let mut norm = VecNormalize::new(2, 1, 0.99);
        for k in 0..50 {
            norm.observe_step(&[k as f32, 100.0 + (k % 2) as f32], &mut [0.0], &[false]);
        }
        let mut out = Vec::new();
        norm.normalize_obs(&[24.5, 1e6, 0.0, 100.5], &mut out);
        assert!(out[0].abs() < 1e-3, "{out:?}");
        assert_eq!(out[1], 10.0, "clipped");
        assert!(out[2] < -1.5 && out[3].abs() < 0.05, "{out:?}");
    }

    #[test]
    fn checkpoint_round_trip_continues_identically() {
        let mut a = VecNormalize::new(3, 2, 0.98);
        a.observe_reset(&[0.1, 0.2, 0.3, 0.4, 0.5, 0.6]);
        a.observe_step(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &mut [0.7, -0.2], &[false, true]);
        let mut b: VecNormalize = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
        assert_eq!(a, b);
        let (mut oa, mut ob) = ([1.5f32, 0.25], [1.5f32, 0.25]);
        a.observe_step(&[0.5; 6], &mut oa, &[false, false]);
        b.observe_step(&[0.5; 6], &mut ob, &[false, false]);
        assert_eq!(oa, ob);
        assert_eq!(a, b);
    }
}
