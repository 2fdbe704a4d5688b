//! `serve`: start the server, train on the chunks actors deliver, publish weights, checkpoint.
//!
//! The update itself is the in-process one ([`Updater::update`] on a [`Rollout`] of the run's
//! env count); only where the rollout comes from differs (see [`super::assemble`]).
use super::assemble::{AsyncBatch, Offer, SyncBatch};
use super::registry::Registry;
use super::validate::ChunkSpec;
use super::{local_actors, Inbound, Progress, ServeOptions, Shared};
use crate::agent::Agent;
use crate::checkpoint::{self, TrainState};
use crate::progress::{ProgressLog, ProgressRow};
use crate::summary::Summary;
use crate::update::Updater;
use anyhow::{bail, Context, Result};
use soap_common::acting::EpisodeStats;
use soap_common::config::TrainConfig;
use soap_common::env::{make_env, Environment, Space};
use soap_common::normalize::NormStats;
use soap_common::trajectory::Rollout;
use soap_proto::{EnvSpec, RunInfo, Weights};
use std::collections::HashMap;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// How often the loop wakes without a chunk to check timeouts and signals.
const TICK: Duration = Duration::from_millis(100);
/// How long actors get to see the final "finished" weights before the server stops.
const FAREWELL: Duration = Duration::from_millis(1500);
/// Longest wait for open gRPC streams to close at shutdown.
const SERVER_DRAIN: Duration = Duration::from_secs(3);

/// Trains `config` with actors that connect to `opts.listen`; returns the summary it writes.
pub fn serve(config: &TrainConfig, opts: &ServeOptions) -> Result<Summary> {
    let started = Instant::now();
    std::fs::create_dir_all(&opts.run_dir).with_context(|| format!("cannot create {}", opts.run_dir.display()))?;
    let probe = make_env(&config.env)?;
    let mut agent = Agent::new(config, probe.observation_space(), probe.action_space())?;
    let mut updater = Updater::new(config.seed);
    let mut normalizer: Option<NormStats> = None;
    let (mut updates, mut version, mut env_steps, mut stats, mut prior_wall) =
        (0u64, 0u64, 0u64, EpisodeStats::default(), 0.0);
    if opts.resume {
        let loaded = checkpoint::load(&opts.run_dir)?;
        if loaded.state.config.algo != config.algo || loaded.state.config.env != config.env {
            bail!("checkpoint in {} is for a different env/algo", opts.run_dir.display());
        }
        checkpoint::restore_agent(&mut agent, &loaded)?;
        let s = loaded.state;
        updater = Updater::with_rng(s.updater_rng);
        // An in-process checkpoint counts its steps and episodes in its collector.
        match &s.collector {
            Some(c) => (env_steps, stats) = (c.env_steps(), c.stats().clone()),
            None => (env_steps, stats) = (s.env_steps, s.stats.clone()),
        }
        (updates, version, prior_wall) = (s.updates, s.version, s.wall_s);
        normalizer = s
            .normalizer
            .or_else(|| s.collector.as_ref().and_then(|c| c.normalizer()).map(NormStats::of));
    }
    if config.ppo.normalize && normalizer.is_none() {
        normalizer = Some(NormStats::new(probe.observation_space().raw_dim()));
    }
    std::fs::write(opts.run_dir.join("config.toml"), toml::to_string(config)?).context("cannot write config.toml")?;

    let n_envs = config.ppo.n_envs;
    let run_id = format!("{}-{}-s{}-{}", config.env, config.algo, config.seed, std::process::id());
    let (obs_space, action_space) = (probe.observation_space(), probe.action_space());
    let n_actions = match action_space {
        Space::Discrete(n) => Some(n),
        Space::Box { .. } => None,
    };
    let spec = ChunkSpec {
        n_options: config.n_options(),
        obs_dim: obs_space.raw_dim(),
        act_dim: action_space.raw_dim(),
        n_actions,
        chunk_steps: config.ppo.n_steps,
    };
    let shm_prefix = if opts.shm {
        soap_common::transport::ShmConfig::for_run(run_id.clone(), opts.max_chunk_bytes).service_prefix()
    } else {
        String::new()
    };
    let info = RunInfo {
        run_id: run_id.clone(),
        env: Some(EnvSpec {
            env_id: config.env.clone(),
            obs_dim: spec.obs_dim as u32,
            act_dim: spec.act_dim as u32,
            n_actions: n_actions.unwrap_or(0) as u32,
            n_options: spec.n_options as u32,
        }),
        shm_prefix,
        sync: opts.sync,
        chunk_steps: spec.chunk_steps as u32,
        total_envs: n_envs as u32,
        max_chunk_bytes: opts.max_chunk_bytes as u64,
        finished: false,
    };
    let (chunk_tx, mut chunk_rx) = mpsc::channel::<Inbound>(opts.queue_chunks);
    let first = weights_message(&agent, version, &normalizer, false, if opts.sync { 0 } else { 1 })?;
    let (weights_tx, _) = watch::channel(Arc::new(first));
    let shared = Arc::new(Shared {
        info,
        config: config.clone(),
        config_json: serde_json::to_string(config)?,
        spec,
        token: opts.token.clone(),
        status_needs_token: opts.status_needs_token,
        registry: Mutex::new(Registry::new(n_envs, opts.sync)),
        progress: Mutex::new(Progress {
            env_steps,
            updates,
            ..Progress::default()
        }),
        version: std::sync::atomic::AtomicU64::new(version),
        chunks: chunk_tx,
        queue_capacity: opts.queue_chunks,
        weights: weights_tx,
        finished: std::sync::atomic::AtomicBool::new(false),
        shutdown: tokio_util::sync::CancellationToken::new(),
    });

    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("learner-grpc")
        .build()
        .context("cannot start the tokio runtime")?;
    // Shared memory first: an actor that learns the run id from GetRunInfo must find the
    // services already there.
    let shm = if opts.shm {
        Some(super::shm_bridge::start(Arc::clone(&shared))?)
    } else {
        None
    };
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(opts.listen))
        .with_context(|| format!("cannot listen on {}", opts.listen))?;
    let addr = listener.local_addr()?;
    std::fs::write(opts.run_dir.join("listen.addr"), addr.to_string()).context("cannot write listen.addr")?;
    println!(
        "learner: run {run_id} listening on {addr} ({} mode, {n_envs} envs)",
        if opts.sync { "sync" } else { "async" }
    );
    let server_stop = tokio_util::sync::CancellationToken::new();
    let server = runtime.spawn(super::server::run_server(
        Arc::clone(&shared),
        listener,
        opts.clone(),
        server_stop.clone(),
    ));
    runtime.spawn(super::server::watch_signals(shared.shutdown.clone()));
    let mut children = local_actors::spawn(opts, addr, n_envs)?;

    let label = format!(
        "{} {} s{} ({})",
        config.algo,
        config.env,
        config.seed,
        if opts.sync { "sync" } else { "async" }
    );
    let mut progress = ProgressLog::open(&opts.run_dir, label, config.total_steps, env_steps, opts.quiet)?;
    let mut sync_batch = SyncBatch::new(n_envs, version);
    let mut async_batch = AsyncBatch::new(n_envs, opts.max_policy_lag);
    let stop = opts.stop_at.unwrap_or(config.total_steps).min(config.total_steps);
    let handle = runtime.handle().clone();
    let mut result = Ok(());
    while env_steps < stop && !shared.shutdown.is_cancelled() {
        shared
            .registry
            .lock()
            .expect("registry lock")
            .expire(opts.actor_timeout);
        let chunk_budget = budget(&shared, opts.sync, opts.budget_slack);
        if chunk_budget != shared.weights.borrow().chunk_budget && !opts.sync {
            // Actors came or went: re-announce this version with the new budget, so the
            // others cover a lost actor's share instead of waiting for a version that needs it.
            let w = Weights {
                chunk_budget,
                ..Weights::clone(&shared.weights.borrow())
            };
            shared.weights.send_replace(Arc::new(w));
        }
        if let Some(c) = children.as_mut() {
            c.reap();
        }
        let Ok(Some(inbound)) = handle.block_on(async { tokio::time::timeout(TICK, chunk_rx.recv()).await }) else {
            continue;
        };
        if let (Some(global), Some(report)) = (normalizer.as_mut(), inbound.normalizer_report.as_ref()) {
            // Every admitted chunk's data was really seen by an env, stale or not (as SB3
            // updates its statistics on every step).
            global.merge(report);
        }
        let offer = if opts.sync {
            sync_batch.offer(inbound.first_env, inbound.rollout)
        } else {
            async_batch.offer(inbound.rollout, version)
        };
        // Episodes count when their steps are trained on, so returns describe the data used.
        match offer {
            Offer::Taken => stats.extend(&inbound.episodes),
            Offer::Stale => shared.registry.lock().expect("registry lock").counters.stale_chunks += 1,
        }
        while env_steps < stop {
            let rollout: Option<Rollout> = if opts.sync {
                sync_batch.take()
            } else {
                async_batch.take()
            };
            let Some(rollout) = rollout else { break };
            env_steps += rollout.shape.len() as u64;
            let progress_remaining = 1.0 - env_steps as f64 / config.total_steps as f64;
            let update = match updater.update(&mut agent, config, &rollout, progress_remaining) {
                Ok(u) => u,
                Err(e) => {
                    result = Err(e);
                    break;
                }
            };
            updates += 1;
            version += 1;
            shared.version.store(version, Ordering::SeqCst);
            let chunk_budget = budget(&shared, opts.sync, opts.budget_slack);
            shared.weights.send_replace(Arc::new(weights_message(
                &agent,
                version,
                &normalizer,
                false,
                chunk_budget,
            )?));
            let sps = progress.sps(env_steps);
            progress.record(&ProgressRow::new(env_steps, updates, &stats, sps, &update))?;
            let mut p = shared.progress.lock().expect("progress lock");
            *p = Progress {
                env_steps,
                updates,
                sps,
                ep_return_mean: stats.mean_return(),
                ep_len_mean: stats.mean_len(),
                episodes: stats.total(),
                losses: update,
                checkpoints: p.checkpoints,
            };
            drop(p);
            if opts.checkpoint_every > 0 && updates % opts.checkpoint_every == 0 {
                let state = train_state(
                    config,
                    updates,
                    version,
                    prior_wall + started.elapsed().as_secs_f64(),
                    &agent,
                    &updater,
                    env_steps,
                    &stats,
                    &normalizer,
                );
                checkpoint::save(&opts.run_dir, &agent, &state)?;
                shared.progress.lock().expect("progress lock").checkpoints += 1;
            }
        }
        if result.is_err() {
            break;
        }
    }
    // Announce the end first, so actors hear "finished" rather than a closed stream; then
    // close the queue, which releases any sender waiting on it (a gRPC handler, the shm
    // bridge) so shutdown cannot wait on a full queue.
    shared.finished.store(true, Ordering::SeqCst);
    shared
        .weights
        .send_replace(Arc::new(weights_message(&agent, version, &normalizer, true, 0)?));
    drop(chunk_rx);
    progress.flush()?;
    let interrupted = env_steps < stop;
    let wall_s = prior_wall + started.elapsed().as_secs_f64();
    let state = train_state(
        config,
        updates,
        version,
        wall_s,
        &agent,
        &updater,
        env_steps,
        &stats,
        &normalizer,
    );
    checkpoint::save(&opts.run_dir, &agent, &state)?;
    shared.progress.lock().expect("progress lock").checkpoints += 1;

    // Give actors a moment to hear it, then stop serving.
    std::thread::sleep(FAREWELL);
    if let Some(c) = children.as_mut() {
        c.stop(Duration::from_secs(3));
    }
    drop(shm);
    server_stop.cancel();
    // Graceful shutdown waits for open streams; an actor that never hangs up must not hold
    // the learner, so the wait is bounded.
    let _ = runtime.block_on(async { tokio::time::timeout(SERVER_DRAIN, server).await });
    runtime.shutdown_timeout(Duration::from_secs(1));
    result?;
    if interrupted && !opts.quiet {
        println!(
            "learner: stopped at {env_steps} env steps; checkpoint in {} (continue with --resume)",
            opts.run_dir.display()
        );
    }
    let summary = Summary::new(config, env_steps, updates, &stats, wall_s);
    summary.write(&opts.run_dir)?;
    Ok(summary)
}

/// The checkpointed state of a distributed run (its envs live in the actors).
#[allow(clippy::too_many_arguments)]
fn train_state(
    config: &TrainConfig,
    updates: u64,
    version: u64,
    wall_s: f64,
    agent: &Agent,
    updater: &Updater,
    env_steps: u64,
    stats: &EpisodeStats,
    normalizer: &Option<NormStats>,
) -> TrainState {
    TrainState {
        config: config.clone(),
        updates,
        version,
        wall_s,
        adam_step: agent.adam.state().step,
        updater_rng: updater.rng.clone(),
        collector: None,
        env_steps,
        stats: stats.clone(),
        normalizer: normalizer.clone(),
    }
}

/// One weights version as actors receive it: parameters and the statistics to normalise with.
fn weights_message(
    agent: &Agent,
    version: u64,
    normalizer: &Option<NormStats>,
    finished: bool,
    chunk_budget: u32,
) -> Result<Weights> {
    let normalizer = match normalizer {
        Some(n) => serde_json::to_vec(n)?.into(),
        None => Default::default(),
    };
    Ok(Weights {
        version,
        safetensors: weights_bytes(agent)?.into(),
        finished,
        normalizer,
        chunk_budget,
    })
}

/// The async chunk budget for the actors connected now (0 in sync mode).
fn budget(shared: &Shared, sync: bool, slack: f64) -> u32 {
    if sync {
        0
    } else {
        shared
            .registry
            .lock()
            .expect("registry lock")
            .chunk_budget(shared.config.ppo.n_envs, slack)
    }
}

/// The current parameters as safetensors bytes.
pub fn weights_bytes(agent: &Agent) -> Result<Vec<u8>> {
    let data = agent
        .varmap
        .data()
        .lock()
        .map_err(|_| anyhow::anyhow!("VarMap lock poisoned"))?;
    let tensors: HashMap<String, _> = data.iter().map(|(k, v)| (k.clone(), v.as_tensor().clone())).collect();
    Ok(soap_proto::weights::encode(&tensors)?)
}
