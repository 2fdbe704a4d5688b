//! `RUN_DIR/summary.json`: the run's result in the paper's terms.
use serde::{Deserialize, Serialize};
use soap_common::acting::EpisodeStats;
use soap_common::config::TrainConfig;
use soap_common::timing::PhaseTimes;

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
    /// Minibatch-step backend of the learner (`fast` or `candle`); with the thread count it
    /// fixes the parameters a seed gives (ARCHITECTURE.md, "The fast learner").
    #[serde(default)]
    pub learner_backend: String,
    /// Threads of the learner's minibatch steps.
    #[serde(default)]
    pub learner_threads: usize,
    /// Device of the learner's candle model (`cpu`, `cuda:N`).
    #[serde(default)]
    pub learner_device: String,
    /// Where the wall time went, per phase (ARCHITECTURE.md, "Where the time goes"); what no
    /// phase covers (start-up, an update's own bookkeeping) is `wall_s` minus their sum, less
    /// `env_s` and `policy_s`, which are parts of `acting_s`.
    #[serde(default)]
    pub time: PhaseTimes,
}

impl Summary {
    /// The summary of a run of `config` that trained on `env_steps` in `wall_s` seconds.
    pub fn new(config: &TrainConfig, env_steps: u64, updates: u64, episodes: &EpisodeStats, wall_s: f64) -> Self {
        let finite = |x: f64| x.is_finite().then_some(x);
        Self {
            env: config.env.clone(),
            algo: config.algo.to_string(),
            seed: config.seed,
            n_options: config.n_options(),
            env_steps,
            total_steps: config.total_steps,
            updates,
            episodes: episodes.total(),
            final_return_mean: finite(episodes.mean_return()),
            final_len_mean: finite(episodes.mean_len()),
            wall_s,
            sps: env_steps as f64 / wall_s.max(1e-9),
            learner_backend: String::new(),
            learner_threads: 0,
            learner_device: String::new(),
            time: PhaseTimes::default(),
        }
    }

    /// Writes `run_dir/summary.json` ([`crate::run_file::write_atomic`]).
    pub fn write(&self, run_dir: &std::path::Path) -> anyhow::Result<()> {
        let json = serde_json::to_string_pretty(self)?;
        crate::run_file::write_atomic(&run_dir.join("summary.json"), json.as_bytes())
    }

    /// The one-line result both binaries print.
    pub fn line(&self) -> String {
        format!(
            "{} {} seed {}: final_return_mean {} after {} env steps ({} episodes) in {:.1} s ({:.0} steps/s)",
            self.algo,
            self.env,
            self.seed,
            self.final_return_mean
                .map_or("n/a (no episode finished)".to_string(), |r| format!("{r:.4}")),
            self.env_steps,
            self.episodes,
            self.wall_s,
            self.sps
        )
    }
}
