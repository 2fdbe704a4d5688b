//! The training loop, once for every kind of run: rollouts come from a [`RolloutSource`]
//! (in-process acting, or actor processes), everything else happens here.
//!
//! ```text
//! start or resume → loop { next rollout → backward pass + PPO epochs → weights v+1 →
//!                          progress row → checkpoint every K updates }
//!                 → (always, error or not) close the source → final checkpoint → summary
//! ```
//! SIGINT/SIGTERM cancel the run's token: the loop stops at the next rollout boundary and takes
//! the same exit path as a finished run. A loop stepping Python envs in this process also keeps
//! the checkpoint of its last rollout boundary in memory, written when a signal or a hung env
//! call keeps it from reaching that path ([`shutdown::LastBoundary`]).
use crate::agent::Agent;
use crate::checkpoint::{self, Snapshot, SourceState, TrainState};
use crate::engine::Backend;
use crate::evaluation::{Boundary, EvalOptions, Evaluator};
use crate::progress::{self, ProgressLog, ProgressRow};
use crate::serve::{Progress, ServeOptions};
use crate::shutdown;
use crate::source::local::InProcess;
use crate::source::remote::{Actors, RunStart};
use crate::source::RolloutSource;
use crate::summary::Summary;
use crate::update::Updater;
use anyhow::{bail, Context, Result};
use soap_common::acting::EpisodeStats;
use soap_common::config::TrainConfig;
use soap_common::model::DeviceChoice;
use soap_common::timing::{lap, PhaseTimes};
use soap_envs::{make_env, Environment};
use std::path::{Path, PathBuf};
use std::time::Instant;
use tokio_util::sync::CancellationToken;

/// How to run, besides the config.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory.
    pub run_dir: PathBuf,
    /// Continue from `run_dir/checkpoint`.
    pub resume: bool,
    /// Stop early at this many env steps (with a checkpoint), schedules still over total_steps.
    pub stop_at: Option<u64>,
    /// Checkpoint every this many updates (and always at the end); 0 = only at the end.
    pub checkpoint_every: u64,
    /// No console progress.
    pub quiet: bool,
    /// Implementation of the minibatch steps (ARCHITECTURE.md, "The fast learner").
    pub backend: Backend,
    /// Threads of the fast backend's minibatch steps (≥ 1).
    pub threads: usize,
    /// Lanes of in-process acting (`--acting-lanes`; ≥ 1): the rollout's bits do not depend on it.
    pub acting_lanes: usize,
    /// Where the candle model lives (ARCHITECTURE.md, "CUDA"); off the CPU, the minibatch steps
    /// run on candle whatever `backend` says (`update::fast_covers`).
    pub device: DeviceChoice,
    /// Evaluations of the deterministic policy during training (`--eval-every`); `None` for none.
    /// A run option, not config: the checkpoints are the same with evaluation or without.
    pub eval: Option<EvalOptions>,
}

/// Where acting happens.
#[derive(Clone, Debug)]
pub enum Acting {
    /// The learner steps the envs itself.
    InProcess,
    /// Actor processes connect to the learner and step them.
    Actors(Box<ServeOptions>),
}

/// The config saved in a run's checkpoint, with `total_steps` optionally raised.
pub fn resume_config(run_dir: &Path, total_steps: Option<u64>) -> Result<TrainConfig> {
    let loaded = checkpoint::load(run_dir)?;
    let mut config = loaded.state.config;
    if let Some(n) = total_steps {
        config.total_steps = n;
    }
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("{}: {e}", run_dir.display()))?;
    Ok(config)
}

/// Refuses a fresh start in a run directory that holds a checkpoint: the new run's first
/// checkpoint would replace it, and its progress.csv would be overwritten.
pub fn check_run_dir(opts: &RunOptions) -> Result<()> {
    if !opts.resume && checkpoint::exists(&opts.run_dir) {
        bail!(
            "{} already holds a checkpoint: continue it with --resume {0}, or pick another --run-dir",
            opts.run_dir.display()
        );
    }
    Ok(())
}

/// The loop's counters, restored from a checkpoint on resume.
#[derive(Default)]
struct Counters {
    updates: u64,
    version: u64,
    env_steps: u64,
    stats: EpisodeStats,
    checkpoints: u64,
    skipped_minibatches: u64,
    prior_wall: f64,
    /// The row of the last update, kept with a checkpoint for when writing it to the file fails.
    last_row: Option<ProgressRow>,
    /// Where the run's time went, over all invocations.
    times: PhaseTimes,
}

/// Trains `config` to `total_steps` (or `opts.stop_at`) acting as `acting` says; returns the
/// summary it also writes.
pub fn run(config: &TrainConfig, opts: &RunOptions, acting: &Acting) -> Result<Summary> {
    let started = Instant::now();
    let run_dir = &opts.run_dir;
    check_run_dir(opts)?;
    std::fs::create_dir_all(run_dir).with_context(|| format!("cannot create {}", run_dir.display()))?;
    let device = opts.device.open()?;
    let probe = make_env(&config.env)?;
    let mut agent = Agent::new_on(
        config,
        probe.observation_space(),
        probe.action_space(),
        probe.image_shape(),
        &device,
    )?;
    let (mut counters, mut updater, resumed_source) = start_or_resume(config, opts, &mut agent)?;
    crate::run_file::write_atomic(&run_dir.join("config.toml"), toml::to_string(config)?.as_bytes())?;
    let resumed_at = opts.resume.then_some(counters.env_steps);
    let obs_dim = probe.observation_space().raw_dim();
    let mut evaluator = opts
        .eval
        .map(|e| Evaluator::start(e, config, obs_dim, run_dir, resumed_at, opts.quiet))
        .transpose()?;

    let shutdown = CancellationToken::new();
    let (_signals, boundary) = watch_for_stops(config, acting, run_dir, &shutdown)?;
    let mut source = open_source(
        config,
        opts,
        acting,
        &agent,
        counters.version,
        resumed_source,
        &shutdown,
    )?;

    let stop = opts.stop_at.unwrap_or(config.total_steps).min(config.total_steps);
    let label = label(config, acting);
    let from = progress::Start {
        env_steps: counters.env_steps,
        updates: counters.updates,
        last_row: counters.last_row,
    };
    // Kept past the loop: the last evaluation's scalars are written after the final checkpoint.
    let mut progress_log = None;
    let trained = ProgressLog::open(run_dir, label, config.total_steps, from, opts.quiet).and_then(|progress| {
        let mut parts = Loop {
            agent: &mut agent,
            updater: &mut updater,
            source: source.as_mut(),
            progress: progress_log.insert(progress),
            boundary: boundary.as_ref(),
            evaluator: evaluator.as_mut(),
        };
        parts.train(config, opts, stop, &mut counters, &shutdown, started)
    });
    // Every path ends here: actors are told, threads stop, and the state reached is saved.
    if let Some(boundary) = &boundary {
        boundary.release();
    }
    // Only a run that reached its budget tells actors it is over: after an error or a signal
    // they keep reconnecting, so a restarted learner (compose, Kubernetes) finds them again.
    let finished = trained.is_ok() && counters.env_steps >= stop;
    source.close(&agent, counters.version, finished);
    shutdown.cancel();
    let wall_s = counters.prior_wall + started.elapsed().as_secs_f64();
    let state = train_state(config, &counters, wall_s, &agent, &updater, source.as_ref());
    let saved = checkpoint::save(run_dir, &agent, state);
    // The evaluation in flight (and one waiting) ends before the summary, so its row is written.
    if let Some(evaluator) = &mut evaluator {
        evaluator.finish(progress_log.as_mut());
    }
    // The console bar ends here, before the lines below.
    drop(progress_log);
    match (trained, saved) {
        (Err(e), Ok(())) => {
            return Err(e.context(format!("training stopped; checkpoint saved in {}", run_dir.display())))
        }
        (Err(e), Err(ce)) => {
            return Err(e.context(format!("training stopped and the final checkpoint failed too: {ce:#}")))
        }
        (Ok(()), Err(ce)) => return Err(ce.context("cannot write the final checkpoint")),
        (Ok(()), Ok(())) => {}
    }
    if counters.env_steps < stop && !opts.quiet {
        println!(
            "learner: stopped at {} env steps; checkpoint in {} (continue with --resume)",
            counters.env_steps,
            run_dir.display()
        );
    }
    write_summary(config, opts, &counters, &updater, wall_s)
}

/// The signal watcher on its own runtime (kept alive by the caller) and, for a run that steps
/// Python envs in this process, the last rollout boundary that a signal or a hung env call
/// writes when the loop cannot reach its exit path.
fn watch_for_stops(
    config: &TrainConfig,
    acting: &Acting,
    run_dir: &Path,
    shutdown: &CancellationToken,
) -> Result<(tokio::runtime::Runtime, Option<shutdown::LastBoundary>)> {
    let signals = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .thread_name("learner-signals")
        .build()
        .context("cannot start the signal watcher")?;
    let boundary = python_in_process(config, acting).then(|| shutdown::LastBoundary::new(run_dir.to_path_buf()));
    if let Some(boundary) = &boundary {
        let on_hang = boundary.clone();
        soap_envs::gym::watchdog::set_hang_hook(Box::new(move |reason| {
            on_hang.stop(reason, soap_envs::gym::watchdog::HUNG_EXIT);
            soap_envs::gym::watchdog::exit_hung(reason)
        }));
    }
    signals.spawn(shutdown::watch_signals(shutdown.clone(), boundary.clone()));
    Ok((signals, boundary))
}

/// Writes and returns the run's summary.json.
fn write_summary(
    config: &TrainConfig,
    opts: &RunOptions,
    counters: &Counters,
    updater: &Updater,
    wall_s: f64,
) -> Result<Summary> {
    let mut summary = Summary::new(config, counters.env_steps, counters.updates, &counters.stats, wall_s);
    (summary.learner_backend, summary.learner_threads) = (updater.engine().0.to_string(), updater.engine().1);
    summary.learner_device = opts.device.to_string();
    summary.time = counters.times;
    summary.write(&opts.run_dir)?;
    Ok(summary)
}

/// The counters and shuffling RNG to start from, and the source's saved state on a resume
/// (whose parameters and Adam moments go into `agent`).
fn start_or_resume(
    config: &TrainConfig,
    opts: &RunOptions,
    agent: &mut Agent,
) -> Result<(Counters, Updater, Option<SourceState>)> {
    if !opts.resume {
        let updater = Updater::new(config.seed).with_engine_for(config.algo, agent, opts.backend, opts.threads);
        return Ok((Counters::default(), updater, None));
    }
    let loaded = checkpoint::load(&opts.run_dir)?;
    if loaded.state.config.algo != config.algo || loaded.state.config.env != config.env {
        bail!("checkpoint in {} is for a different env/algo", opts.run_dir.display());
    }
    checkpoint::restore_agent(agent, &loaded)?;
    let s = loaded.state;
    let counters = Counters {
        updates: s.updates,
        version: s.version,
        env_steps: s.env_steps,
        stats: s.stats,
        prior_wall: s.wall_s,
        last_row: s.last_row,
        times: s.time,
        ..Counters::default()
    };
    let updater = Updater::with_rng(s.updater_rng).with_engine_for(config.algo, agent, opts.backend, opts.threads);
    Ok((counters, updater, Some(s.source)))
}

/// The run's name on progress lines.
fn label(config: &TrainConfig, acting: &Acting) -> String {
    let base = format!("{} {} s{}", config.algo, config.env, config.seed);
    match acting {
        Acting::InProcess => base,
        Acting::Actors(s) => format!("{base} ({})", if s.sync { "sync" } else { "async" }),
    }
}

/// Builds the source of `acting`, from the resumed state when there is one.
fn open_source(
    config: &TrainConfig,
    opts: &RunOptions,
    acting: &Acting,
    agent: &Agent,
    version: u64,
    resumed: Option<SourceState>,
    shutdown: &CancellationToken,
) -> Result<Box<dyn RolloutSource>> {
    Ok(match acting {
        Acting::InProcess => {
            let collector = match resumed {
                None => None,
                Some(SourceState::InProcess { collector }) => Some(*collector),
                Some(SourceState::Actors { .. }) => bail!(
                    "checkpoint in {} is from a distributed run: resume it with --listen",
                    opts.run_dir.display()
                ),
            };
            Box::new(InProcess::new(config, collector, opts.acting_lanes, agent, version)?)
        }
        Acting::Actors(serve) => {
            // An in-process checkpoint may continue with actors: its statistics carry over.
            let normalizer = match resumed {
                None => None,
                Some(SourceState::Actors { normalizer }) => normalizer,
                Some(SourceState::InProcess { collector }) => {
                    collector.normalizer().map(soap_common::normalize::NormStats::of)
                }
            };
            let from = RunStart {
                version,
                normalizer,
                resumed: opts.resume,
            };
            Box::new(Actors::start(
                config,
                serve,
                &opts.run_dir,
                agent,
                from,
                shutdown.clone(),
            )?)
        }
    })
}

/// Whether acting runs Python envs in this process (calls that cannot be interrupted).
fn python_in_process(config: &TrainConfig, acting: &Acting) -> bool {
    matches!(acting, Acting::InProcess) && soap_envs::gym::gym_id(&config.env).is_some()
}

/// What the loop works on, borrowed for its duration.
struct Loop<'a> {
    agent: &'a mut Agent,
    updater: &'a mut Updater,
    source: &'a mut dyn RolloutSource,
    progress: &'a mut ProgressLog,
    /// Kept up to date at every rollout boundary, when the run has one.
    boundary: Option<&'a shutdown::LastBoundary>,
    /// Evaluations during training, when the run has them.
    evaluator: Option<&'a mut Evaluator>,
}

impl Loop<'_> {
    /// The loop proper: until `stop` env steps or a cancel.
    fn train(
        &mut self,
        config: &TrainConfig,
        opts: &RunOptions,
        stop: u64,
        c: &mut Counters,
        shutdown: &CancellationToken,
        started: Instant,
    ) -> Result<()> {
        let Loop {
            agent,
            updater,
            source,
            progress,
            boundary,
            evaluator,
        } = self;
        let boundary = *boundary;
        // The state at a rollout boundary, serialised once for the periodic checkpoint, the
        // boundary a stop that cannot wait writes, and an evaluation's `best/`.
        let state_at = |agent: &Agent, updater: &Updater, source: &dyn RolloutSource, c: &Counters| {
            let wall_s = c.prior_wall + started.elapsed().as_secs_f64();
            train_state(config, c, wall_s, agent, updater, source)
        };
        if let Some(boundary) = boundary {
            boundary.keep(Snapshot::take(agent, state_at(agent, updater, &**source, c))?);
        }
        let mut clock = Instant::now();
        while c.env_steps < stop && !shutdown.is_cancelled() {
            let Some(collected) = source.next()? else { break };
            c.times.acting_s += lap(&mut clock);
            c.env_steps += collected.rollout.shape.len() as u64;
            c.stats.extend(collected.episodes);
            let progress_remaining = 1.0 - c.env_steps as f64 / config.total_steps as f64;
            let update = updater.update(agent, config, collected.rollout, progress_remaining)?;
            c.times.add(&updater.take_times());
            c.times.add(&source.take_times());
            lap(&mut clock);
            c.skipped_minibatches += update.skipped;
            c.updates += 1;
            c.version += 1;
            source.publish(agent, c.version)?;
            c.times.publish_s += lap(&mut clock);
            let sps = progress.sps(c.env_steps);
            let row = ProgressRow::new(c.env_steps, c.updates, &c.stats, sps, &update);
            c.last_row = Some(row);
            progress.record(&row, update.learning_rate)?;
            let due = opts.checkpoint_every > 0 && c.updates.is_multiple_of(opts.checkpoint_every);
            let eval_due = evaluator.as_deref().is_some_and(|e| e.due(c.env_steps));
            if due || boundary.is_some() || eval_due {
                let snapshot = Snapshot::take(agent, state_at(agent, updater, &**source, c))?;
                if due {
                    snapshot.write(&opts.run_dir)?;
                    c.checkpoints += 1;
                }
                if let (true, Some(evaluator)) = (eval_due, evaluator.as_deref_mut()) {
                    evaluator.submit(Boundary::with_checkpoint(agent, snapshot.clone())?);
                }
                if let Some(boundary) = boundary {
                    boundary.keep(snapshot);
                }
            }
            source.report(&Progress {
                row,
                checkpoints: c.checkpoints,
                skipped_minibatches: c.skipped_minibatches,
            });
            if let Some(evaluator) = evaluator.as_deref_mut() {
                evaluator.report(progress);
            }
            c.times.logging_s += lap(&mut clock);
        }
        Ok(())
    }
}

/// What a checkpoint saves of the loop and its source.
fn train_state(
    config: &TrainConfig,
    c: &Counters,
    wall_s: f64,
    agent: &Agent,
    updater: &Updater,
    source: &dyn RolloutSource,
) -> TrainState {
    TrainState {
        config: config.clone(),
        updates: c.updates,
        version: c.version,
        wall_s,
        adam_step: agent.adam.steps(),
        updater_rng: updater.rng.clone(),
        env_steps: c.env_steps,
        stats: c.stats.clone(),
        source: source.state(),
        last_row: c.last_row,
        time: c.times,
    }
}
