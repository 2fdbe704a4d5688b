//! Command line of the `learner` binary: flags → validated [`TrainConfig`] (stage one of the
//! two-stage configuration; [`crate::train_local`] builds the runtime objects).
use clap::Parser;
use soap_common::config::{ConfigError, ConfigLayers, TrainConfig};
use std::path::PathBuf;

/// Train option-based memory agents (SOAP, PPOEM) or PPO.
///
/// Without --listen, acting runs in-process. Hyperparameters default to the paper's
/// (SB3 defaults plus per-environment settings) and can be changed with --config and --set.
#[derive(Debug, Parser)]
#[command(name = "learner", version)]
pub struct Cli {
    /// Environment id: corridor-l{L} (L >= 1), CartPole-v1 or a MuJoCo v5 id (HalfCheetah-v5, ...).
    #[arg(long)]
    pub env: Option<String>,
    /// Algorithm: soap, ppoem or ppo.
    #[arg(long)]
    pub algo: Option<String>,
    /// Environment steps to train for (default: the paper's budget for the env).
    #[arg(long)]
    pub total_steps: Option<u64>,
    /// Seed of parameters, environments and sampling.
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML or YAML file with any config keys (env, algo, seed, total_steps, [ppo], [options]).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one config key, e.g. --set ppo.n_steps=128 --set ppo.learning_rate=lin_3e-4.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Where progress.csv, summary.json and the checkpoint go (default runs/ENV-ALGO-sSEED).
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Continue the run in DIR from its checkpoint (config comes from the checkpoint; only
    /// --total-steps may change).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["env", "algo", "seed", "config", "sets"])]
    pub resume: Option<PathBuf>,
    /// Stop (with a checkpoint) once this many env steps are done, as if interrupted; the
    /// schedules still run over --total-steps.
    #[arg(long, value_name = "STEPS")]
    pub stop_at: Option<u64>,
    /// Print the effective config as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
    /// No console progress lines.
    #[arg(long)]
    pub quiet: bool,
}

impl Cli {
    /// Builds the config from the layers the user gave (not used with --resume).
    pub fn train_config(&self) -> Result<TrainConfig, ConfigError> {
        let mut layers = ConfigLayers::new();
        if let Some(path) = &self.config {
            layers = layers.file(path)?;
        }
        for s in &self.sets {
            layers = layers.set(s)?;
        }
        if let Some(env) = &self.env {
            layers = layers.flag("env", env.as_str());
        }
        if let Some(algo) = &self.algo {
            layers = layers.flag("algo", algo.as_str());
        }
        if let Some(n) = self.total_steps {
            layers = layers.flag("total_steps", n as i64);
        }
        if let Some(s) = self.seed {
            layers = layers.flag("seed", s as i64);
        }
        layers.build()
    }
}
