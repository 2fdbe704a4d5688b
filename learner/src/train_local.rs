//! Single-machine training (no `--listen`): the acting loop runs in-process, then the update.
//!
//! Per iteration: collect `n_steps × n_envs` steps with the current weights → backward pass and
//! PPO epochs → new weights version → progress row. At the end (or at `--stop-at`): checkpoint
//! and `summary.json`.
use crate::agent::Agent;
use crate::checkpoint::{self, TrainState};
use crate::progress::{ProgressLog, ProgressRow};
use crate::summary::Summary;
use crate::update::Updater;
use anyhow::{bail, Context, Result};
use soap_common::acting::Collector;
use soap_common::config::TrainConfig;
use soap_common::env::make_env;
use soap_common::env::Environment;
use soap_common::trajectory::Rollout;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to run, besides the config.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory.
    pub run_dir: PathBuf,
    /// Continue from `run_dir/checkpoint`.
    pub resume: bool,
    /// Stop early at this many env steps (with a checkpoint), schedules still over total_steps.
    pub stop_at: Option<u64>,
    /// No console progress.
    pub quiet: bool,
}

/// The config saved in a run's checkpoint, with `total_steps` optionally raised.
pub fn resume_config(run_dir: &Path, total_steps: Option<u64>) -> Result<TrainConfig> {
    let loaded = checkpoint::load(run_dir)?;
    let mut config = loaded.state.config;
    if let Some(n) = total_steps {
        config.total_steps = n;
    }
    Ok(config)
}

/// Trains to `config.total_steps` (or `opts.stop_at`) and returns the summary it also writes.
pub fn run(config: &TrainConfig, opts: &RunOptions) -> Result<Summary> {
    let started = Instant::now();
    std::fs::create_dir_all(&opts.run_dir).with_context(|| format!("cannot create {}", opts.run_dir.display()))?;
    let probe = make_env(&config.env)?;
    let mut agent = Agent::new(config, probe.observation_space(), probe.action_space())?;

    let (mut collector, mut updater, mut updates, mut version, prior_wall) = if opts.resume {
        let loaded = checkpoint::load(&opts.run_dir)?;
        if loaded.state.config.algo != config.algo || loaded.state.config.env != config.env {
            bail!("checkpoint in {} is for a different env/algo", opts.run_dir.display());
        }
        checkpoint::restore_agent(&mut agent, &loaded)?;
        let s = loaded.state;
        let Some(collector) = s.collector else {
            bail!(
                "checkpoint in {} is from a distributed run: resume it with --listen",
                opts.run_dir.display()
            );
        };
        (
            collector,
            Updater::with_rng(s.updater_rng),
            s.updates,
            s.version,
            s.wall_s,
        )
    } else {
        let mut collector = Collector::new(&config.env, config.ppo.n_envs, config.n_options(), config.seed)?;
        if config.ppo.normalize {
            collector = collector.normalized(config.ppo.gamma);
        }
        (collector, Updater::new(config.seed), 0, 0, 0.0)
    };
    std::fs::write(opts.run_dir.join("config.toml"), toml::to_string(config)?).context("cannot write config.toml")?;

    let stop = opts.stop_at.unwrap_or(config.total_steps).min(config.total_steps);
    let label = format!("{} {} s{}", config.algo, config.env, config.seed);
    let mut progress = ProgressLog::open(
        &opts.run_dir,
        label,
        config.total_steps,
        collector.env_steps(),
        opts.quiet,
    )?;
    let mut rollout = Rollout::new(collector.shape(config.ppo.n_steps));
    let mut policy = agent.inference()?;

    while collector.env_steps() < stop {
        rollout.version = version;
        collector.collect(&policy, &mut rollout).context("acting")?;
        let env_steps = collector.env_steps();
        let progress_remaining = 1.0 - env_steps as f64 / config.total_steps as f64;
        let stats = updater.update(&mut agent, config, &rollout, progress_remaining)?;
        updates += 1;
        version += 1;
        policy = agent.inference()?;
        let sps = progress.sps(env_steps);
        progress.record(&ProgressRow::new(env_steps, updates, collector.stats(), sps, &stats))?;
    }
    progress.flush()?;

    let wall_s = prior_wall + started.elapsed().as_secs_f64();
    let state = TrainState {
        config: config.clone(),
        updates,
        version,
        wall_s,
        adam_step: agent.adam.state().step,
        updater_rng: updater.rng.clone(),
        collector: Some(collector.clone()),
        env_steps: collector.env_steps(),
        stats: collector.stats().clone(),
        normalizer: None,
    };
    checkpoint::save(&opts.run_dir, &agent, &state)?;

    let summary = Summary::new(config, collector.env_steps(), updates, collector.stats(), wall_s);
    summary.write(&opts.run_dir)?;
    Ok(summary)
}
