//! Acting in actor processes (`learner --listen ADDR`): the source serves gRPC (and iceoryx2
//! shared memory on this host), turns the chunks actors deliver into rollouts of the run's
//! env count, and broadcasts each new weights version.
//!
//! Threads: a tokio runtime serves gRPC (handlers decode, validate and queue chunks); the shm
//! bridge thread does the same for shared memory; the training thread calls [`Actors::next`],
//! which waits on the queue, so candle never runs on a tokio worker. Synchronous runs take
//! exactly one chunk per env slot and version ([`SyncBatch`]); asynchronous runs take recent
//! chunks of any version ([`AsyncBatch`]). Chunks come in through [`chunks_in`]; weights go out
//! through [`weights_out`].
mod chunks_in;
mod weights_out;

use super::{Collected, RolloutSource};
use crate::agent::Agent;
use crate::checkpoint::SourceState;
use crate::serve::assemble::{AsyncBatch, SyncBatch};
use crate::serve::counters::Counters;
use crate::serve::decoded_budget::{DecodedBudget, MAX_WAITING_DECODED_BYTES};
use crate::serve::episodes::EpisodeTracker;
use crate::serve::local_actors::{self, LocalActors};
use crate::serve::registry::Registry;
use crate::serve::shm_bridge::{self, ShmBridge};
use crate::serve::{server, Inbound, Progress, ServeOptions, Shared};
use anyhow::{Context, Result};
use soap_common::config::TrainConfig;
use soap_common::normalize::NormStats;
use soap_common::trajectory::Rollout;
use soap_envs::{EpisodeInfo, Space, VecEnv};
use soap_proto::chunk::ChunkSpec;
use soap_proto::{EnvSpec, RunInfo};
use std::path::Path;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::runtime::Runtime;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tokio_util::sync::CancellationToken;

/// How long actors get to see the final "finished" weights before the server stops.
const FAREWELL: Duration = Duration::from_millis(1500);
/// Longest wait for open gRPC streams to close at shutdown.
const SERVER_DRAIN: Duration = Duration::from_secs(3);

/// The serving side of a distributed run.
pub struct Actors {
    shared: Arc<Shared>,
    opts: ServeOptions,
    runtime: Runtime,
    chunks: Option<mpsc::Receiver<Inbound>>,
    server: Option<JoinHandle<Result<()>>>,
    stop_server: CancellationToken,
    shm: Option<ShmBridge>,
    children: Option<LocalActors>,
    sync_batch: SyncBatch,
    async_batch: AsyncBatch,
    /// The run's VecNormalize statistics, merged from actor reports (`ppo.normalize` runs).
    normalizer: Option<NormStats>,
    version: u64,
    /// When the current version was published, or slots last changed hands for lack of chunks.
    published: Instant,
    /// Episode returns and lengths computed from the chunks' own rewards and done flags.
    tracker: EpisodeTracker,
    /// Episodes of the chunks taken since the last rollout was handed out.
    pending: Vec<EpisodeInfo>,
    ready: Option<(Rollout, Vec<EpisodeInfo>)>,
    shutdown: CancellationToken,
}

/// Where a distributed run's acting starts from: the weights version to serve first, the
/// VecNormalize statistics carried over from a checkpoint, and whether the run resumes.
#[derive(Clone, Debug, Default)]
pub struct RunStart {
    /// The weights version of `agent` served first.
    pub version: u64,
    /// The resumed run's normaliser statistics, if any.
    pub normalizer: Option<NormStats>,
    /// A resumed run joins every env mid-episode: its first partial episodes do not count.
    pub resumed: bool,
}

/// The gRPC side of [`Actors`] once it listens: the runtime, the shm bridge, the server task.
struct Serving {
    runtime: Runtime,
    shm: Option<ShmBridge>,
    server: JoinHandle<Result<()>>,
    stop_server: CancellationToken,
    addr: std::net::SocketAddr,
}

impl Actors {
    /// Binds `opts.listen`, opens the shm services, starts `--local-actors` and begins serving
    /// weights `from.version` of `agent`.
    pub fn start(
        config: &TrainConfig,
        opts: &ServeOptions,
        run_dir: &Path,
        agent: &Agent,
        from: RunStart,
        shutdown: CancellationToken,
    ) -> Result<Self> {
        // A vector of one env: what the run's envs say about frame stacks and games.
        let probe = VecEnv::new(&config.env, 1, config.seed)?;
        let normalizer = match from.normalizer {
            None if config.ppo.normalize => Some(NormStats::new(probe.observation_space().raw_dim())),
            n => n,
        };
        let n_envs = config.ppo.n_envs;
        let (shared, chunk_rx) = shared_state(config, opts, &probe, agent, from.version, &normalizer)?;
        let serving = serve(&shared, opts, run_dir)?;
        let children = local_actors::spawn(opts, serving.addr, n_envs)?;
        Ok(Self {
            sync_batch: SyncBatch::new(n_envs, from.version),
            async_batch: AsyncBatch::new(n_envs, opts.max_policy_lag),
            shared,
            opts: opts.clone(),
            runtime: serving.runtime,
            chunks: Some(chunk_rx),
            server: Some(serving.server),
            stop_server: serving.stop_server,
            shm: serving.shm,
            children,
            normalizer,
            version: from.version,
            published: Instant::now(),
            tracker: if from.resumed {
                EpisodeTracker::resumed()
            } else {
                EpisodeTracker::new()
            },
            pending: Vec::new(),
            ready: None,
            shutdown,
        })
    }
}

impl RolloutSource for Actors {
    fn next(&mut self) -> Result<Option<Collected<'_>>> {
        self.take_rollout()
    }

    fn publish(&mut self, agent: &Agent, version: u64) -> Result<()> {
        self.announce(agent, version)
    }

    fn report(&mut self, progress: &Progress) {
        *self.shared.progress.lock().expect("progress lock") = progress.clone();
    }

    fn state(&self) -> SourceState {
        SourceState::Actors {
            normalizer: self.normalizer.clone(),
        }
    }

    fn close(&mut self, agent: &Agent, version: u64, finished: bool) {
        // A finished run announces the end first, so actors hear "finished" rather than a
        // closed stream; then the queue closes, which releases any sender waiting on it (a gRPC
        // handler, the shm bridge) so shutdown cannot wait on a full queue.
        if finished {
            self.shared.finished.store(true, Ordering::SeqCst);
            self.announce_finished(agent, version);
        }
        self.chunks = None;
        // Local actors exit once they hear it (else they are stopped: a restarted learner
        // starts its own); others get the same grace before the server stops.
        match (self.children.as_mut(), finished) {
            (Some(c), true) => c.stop(FAREWELL * 2),
            (Some(c), false) => c.stop(Duration::ZERO),
            (None, true) => std::thread::sleep(FAREWELL),
            (None, false) => {}
        }
        self.shm = None;
        self.stop_server.cancel();
        if let Some(server) = self.server.take() {
            // Graceful shutdown waits for open streams; an actor that never hangs up must not
            // hold the learner, so the wait is bounded.
            match self
                .runtime
                .block_on(async { tokio::time::timeout(SERVER_DRAIN, server).await })
            {
                Ok(Ok(Err(e))) => tracing::error!("{e:#}"),
                Ok(Err(e)) => tracing::error!("gRPC server task failed: {e}"),
                _ => {}
            }
        }
    }
}

/// The state the service, the shm bridge and the trainer share, with weights `version` of
/// `agent` published, and the receiving end of the chunk queue.
fn shared_state(
    config: &TrainConfig,
    opts: &ServeOptions,
    probe: &VecEnv,
    agent: &Agent,
    version: u64,
    normalizer: &Option<NormStats>,
) -> Result<(Arc<Shared>, mpsc::Receiver<Inbound>)> {
    // Shared-memory service names allow letters, digits, `-`, `_`, `.`: `gym:ID` loses its colon.
    let env = config.env.replace(':', "_");
    let run_id = format!("{}-{}-s{}-{}", env, config.algo, config.seed, std::process::id());
    let spec = chunk_spec(config, probe);
    let info = run_info(config, opts, &spec, run_id);
    let (chunk_tx, chunk_rx) = mpsc::channel::<Inbound>(opts.queue_chunks);
    let first = weights_out::weights_message(agent, version, normalizer, false, if opts.sync { 0 } else { 1 })?;
    let (weights_tx, _) = watch::channel(Arc::new(first));
    let counters = Arc::new(Counters::default());
    let shared = Arc::new(Shared {
        info,
        config: config.clone(),
        config_wire: soap_proto::TrainConfig::from(config),
        spec,
        token: opts.token.clone(),
        registry: Mutex::new(Registry::new(config.ppo.n_envs, opts.sync, Arc::clone(&counters))),
        counters,
        progress: Mutex::new(Progress::default()),
        version: std::sync::atomic::AtomicU64::new(version),
        chunks: chunk_tx,
        queue_capacity: opts.queue_chunks,
        decoded_budget: DecodedBudget::new(MAX_WAITING_DECODED_BYTES),
        weights: weights_tx,
        finished: std::sync::atomic::AtomicBool::new(false),
    });
    Ok((shared, chunk_rx))
}

/// Starts the runtime and the shm bridge, binds `opts.listen` (its address goes to
/// `run_dir/listen.addr`) and spawns the gRPC server.
fn serve(shared: &Arc<Shared>, opts: &ServeOptions, run_dir: &Path) -> Result<Serving> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("learner-grpc")
        .build()
        .context("cannot start the tokio runtime")?;
    // Shared memory first: an actor that learns the run id from GetRunInfo must find the
    // services already there.
    let shm = if opts.shm {
        Some(shm_bridge::start(Arc::clone(shared))?)
    } else {
        None
    };
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind(opts.listen))
        .with_context(|| format!("cannot listen on {}", opts.listen))?;
    let addr = listener.local_addr()?;
    std::fs::write(run_dir.join("listen.addr"), addr.to_string()).context("cannot write listen.addr")?;
    tracing::info!(
        "run {} listening on {addr} ({} mode, {} envs)",
        shared.info.run_id,
        if opts.sync { "sync" } else { "async" },
        shared.config.ppo.n_envs
    );
    let stop_server = CancellationToken::new();
    let server = runtime.spawn(server::run_server(
        Arc::clone(shared),
        listener,
        opts.clone(),
        stop_server.clone(),
    ));
    Ok(Serving {
        runtime,
        shm,
        server,
        stop_server,
        addr,
    })
}

/// What every chunk of this run must look like, given one of its envs.
fn chunk_spec(config: &TrainConfig, probe: &VecEnv) -> ChunkSpec {
    let (obs_space, action_space) = (probe.observation_space(), probe.action_space());
    let spec = config.policy_spec(obs_space.clone(), action_space.clone(), probe.image_shape());
    let state_dim = spec.chunk_state_dim();
    ChunkSpec {
        n_options: config.n_options(),
        obs_dim: obs_space.raw_dim(),
        act_dim: action_space.raw_dim(),
        n_actions: match action_space {
            Space::Discrete(n) => Some(n),
            Space::Box { .. } => None,
        },
        chunk_steps: config.ppo.n_steps,
        normalize: config.ppo.normalize,
        state_dim,
        // PPOC's and DAC's state0 is the one-hot option each env acted with before the chunk.
        state_one_hot: spec.option_critic.is_some_and(|k| k.draws_before_acting()),
        frame_stack: probe.frame_stack(),
        games: probe.reports_games(),
    }
}

/// What `GetRunInfo` tells an actor before it registers.
fn run_info(config: &TrainConfig, opts: &ServeOptions, spec: &ChunkSpec, run_id: String) -> RunInfo {
    let shm_prefix = if opts.shm {
        soap_proto::shm::ShmConfig::for_run(run_id.clone(), opts.max_chunk_bytes).service_prefix()
    } else {
        String::new()
    };
    RunInfo {
        run_id,
        env: Some(EnvSpec {
            env_id: config.env.clone(),
            obs_dim: spec.obs_dim as u32,
            act_dim: spec.act_dim as u32,
            n_actions: spec.n_actions.unwrap_or(0) as u32,
            n_options: spec.n_options as u32,
        }),
        shm_prefix,
        sync: opts.sync,
        chunk_steps: spec.chunk_steps as u32,
        total_envs: config.ppo.n_envs as u32,
        max_chunk_bytes: opts.max_chunk_bytes as u64,
        finished: false,
    }
}
