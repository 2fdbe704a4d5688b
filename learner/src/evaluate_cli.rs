//! `learner eval --run-dir DIR`: the deterministic policy of a run's checkpoint (ARCHITECTURE.md, "Deterministic
//! evaluation")
//! played for a number of episodes; prints the mean return and writes `DIR/eval.json`.
use crate::cli::EvalArgs;
use anyhow::{Context, Result};
use serde_json::json;
use soap_common::acting::{evaluate, EvalSummary};
use soap_train::played::{load_policy, Checkpointed};

/// Evaluates the checkpoint in `args.run_dir`.
pub fn run(args: &EvalArgs) -> Result<()> {
    let Checkpointed {
        config,
        policy,
        normalizer,
        ..
    } = load_policy(&args.run_dir)?;
    let episodes = evaluate(
        &config.env,
        &policy,
        normalizer.as_ref(),
        args.episodes as usize,
        args.seed,
    )
    .context("evaluation")?;
    let EvalSummary {
        mean_return: mean,
        std_return: std,
        mean_len,
    } = EvalSummary::of(&episodes);
    let report = json!({
        "env": config.env, "algo": config.algo.to_string(), "seed": args.seed, "episodes": episodes.len(),
        "deterministic": true, "return_mean": mean, "return_std": std, "len_mean": mean_len,
        "returns": episodes.iter().map(|e| e.ret).collect::<Vec<_>>(),
    });
    soap_train::run_file::write_atomic(
        &args.run_dir.join("eval.json"),
        serde_json::to_string_pretty(&report)?.as_bytes(),
    )?;
    println!(
        "{} {} deterministic: return {mean:.4} ± {std:.4} over {} episodes (length {mean_len:.1})",
        config.algo,
        config.env,
        episodes.len()
    );
    Ok(())
}
