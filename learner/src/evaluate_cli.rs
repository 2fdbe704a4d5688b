//! `learner eval --run-dir DIR`: the deterministic policy of a run's checkpoint (ARCHITECTURE.md §3.4)
//! played for a number of episodes; prints the mean return and writes `DIR/eval.json`.
use crate::checkpoint;
use crate::cli::EvalArgs;
use anyhow::{Context, Result};
use serde_json::json;
use soap_common::acting::evaluate;
use soap_common::config::TrainConfig;
use soap_common::env::{make_env, Environment};
use soap_common::model::InferenceNet;
use soap_common::normalize::VecNormalize;
use std::path::Path;

/// A run's checkpoint as a playable policy: its config, the network and its frozen
/// observation statistics.
pub(crate) struct Checkpointed {
    pub config: TrainConfig,
    pub policy: InferenceNet,
    pub normalizer: Option<VecNormalize>,
}

/// Loads the checkpoint in `run_dir` as a policy to play.
pub(crate) fn load_policy(run_dir: &Path) -> Result<Checkpointed> {
    let loaded = checkpoint::load(run_dir)?;
    let config = loaded.state.config.clone();
    // A `gym:` run's envs need its imports and kwargs.
    soap_common::env::gym::configure(&config.gym);
    let probe = make_env(&config.env)?;
    let spec = config.policy_spec(probe.observation_space(), probe.action_space(), probe.image_shape());
    let policy = InferenceNet::from_tensors(&spec, &loaded.params)
        .context("the checkpoint does not fit its config's network")?;
    // The run's statistics, frozen (from the collector of an in-process run or the learner's
    // merged statistics of a distributed one).
    let normalizer = loaded.state.normalizer().map(|stats| {
        let mut norm = VecNormalize::new(probe.observation_space().raw_dim(), 1, config.ppo.gamma);
        stats.install(&mut norm);
        norm
    });
    Ok(Checkpointed {
        config,
        policy,
        normalizer,
    })
}

/// Evaluates the checkpoint in `args.run_dir`.
pub fn run(args: &EvalArgs) -> Result<()> {
    let Checkpointed {
        config,
        policy,
        normalizer,
    } = load_policy(&args.run_dir)?;
    let episodes = evaluate(
        &config.env,
        &policy,
        normalizer.as_ref(),
        args.episodes as usize,
        args.seed,
    )
    .context("evaluation")?;
    let n = episodes.len().max(1) as f64;
    let mean = episodes.iter().map(|e| e.ret).sum::<f64>() / n;
    let std = (episodes.iter().map(|e| (e.ret - mean).powi(2)).sum::<f64>() / n).sqrt();
    let mean_len = episodes.iter().map(|e| e.len as f64).sum::<f64>() / n;
    let report = json!({
        "env": config.env, "algo": config.algo.to_string(), "seed": args.seed, "episodes": episodes.len(),
        "deterministic": true, "return_mean": mean, "return_std": std, "len_mean": mean_len,
        "returns": episodes.iter().map(|e| e.ret).collect::<Vec<_>>(),
    });
    std::fs::write(args.run_dir.join("eval.json"), serde_json::to_string_pretty(&report)?)
        .context("cannot write eval.json")?;
    println!(
        "{} {} deterministic: return {mean:.4} ± {std:.4} over {} episodes (length {mean_len:.1})",
        config.algo,
        config.env,
        episodes.len()
    );
    Ok(())
}
