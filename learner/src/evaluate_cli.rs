//! `learner eval --run-dir DIR`: the deterministic policy of a run's checkpoint (ARCHITECTURE.md, "Deterministic
//! evaluation")
//! played for a number of episodes; prints the mean return and writes `DIR/eval.json`, and with
//! `--video` a video of each episode (`crate::video`).
use crate::cli::EvalArgs;
use crate::video::{check_ffmpeg, Recorder};
use anyhow::{Context, Result};
use serde_json::json;
use soap_common::acting::{play, EvalSummary, Until};
use soap_train::played::{load_policy, Checkpointed};
use std::ops::ControlFlow;

/// Evaluates the checkpoint in `args.run_dir`.
pub fn run(args: &EvalArgs) -> Result<()> {
    let Checkpointed {
        config,
        policy,
        normalizer,
        ..
    } = load_policy(&args.run_dir)?;
    let mut recorder = match &args.video {
        None => None,
        Some(dir) => {
            check_ffmpeg()?;
            // gymnasium draws only in the render mode an env is made with.
            let mut gym = config.gym.clone();
            gym.kwargs.entry("render_mode").or_insert_with(|| "rgb_array".into());
            soap_envs::gym::configure(&gym);
            let limit = args.video_episodes.unwrap_or(args.episodes) as usize;
            Some(Recorder::new(dir, args.video_fps, limit)?)
        }
    };
    let mut failure = None;
    let until = Until::Episodes(args.episodes as usize);
    let render = recorder.is_some();
    let episodes = play(
        &config.env,
        &policy,
        normalizer.as_ref(),
        until,
        args.seed,
        render,
        &mut |p| {
            let Some(recorder) = recorder.as_mut() else {
                return ControlFlow::Continue(());
            };
            match recorder.push(p.frame, p.reported_start) {
                Ok(()) => ControlFlow::Continue(()),
                Err(e) => {
                    failure = Some(e);
                    ControlFlow::Break(())
                }
            }
        },
    )
    .context("evaluation")?;
    if let Some(e) = failure {
        return Err(e.context("recording the video"));
    }
    if let Some(recorder) = &mut recorder {
        recorder.finish()?;
        for (path, pictures) in &recorder.written {
            println!("{} ({pictures} pictures)", path.display());
        }
    }
    let EvalSummary {
        mean_return: mean,
        std_return: std,
        mean_len,
    } = EvalSummary::of(&episodes);
    let report = json!({
        "env": config.env, "algo": config.algo.to_string(), "seed": args.seed, "episodes": episodes.len(),
        "deterministic": true, "return_mean": mean, "return_std": std, "len_mean": mean_len,
        "returns": episodes.iter().map(|e| e.ret).collect::<Vec<_>>(),
        "lengths": episodes.iter().map(|e| e.len).collect::<Vec<_>>(),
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
