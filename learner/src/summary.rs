//! `RUN_DIR/summary.json`: the run's result in the paper's terms.
use serde::{Deserialize, Serialize};

/// The figures a run ends with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Environment id.
    pub env: String,
    /// Algorithm id.
    pub algo: String,
    /// Seed.
    pub seed: u64,
    /// Options the model has (1 for PPO).
    pub n_options: usize,
    /// Environment steps done.
    pub env_steps: u64,
    /// Budget the schedules ran over.
    pub total_steps: u64,
    /// Updates done.
    pub updates: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Mean training return over the last 100 episodes (SB3 `ep_rew_mean`); null before any.
    pub final_return_mean: Option<f64>,
    /// Mean episode length over the last 100 episodes.
    pub final_len_mean: Option<f64>,
    /// Wall-clock seconds over all invocations (a resumed run adds up).
    pub wall_s: f64,
    /// env_steps / wall_s.
    pub sps: f64,
}
