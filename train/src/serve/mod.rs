//! The distributed learner (`learner --listen ADDR`): gRPC server, optional shared-memory data
//! plane, optional local actor processes, and the training loop (ARCHITECTURE.md, "Overview", "Distribution",
//! "Reliability and security").
//!
//! Threads: a tokio runtime serves gRPC (handlers validate chunks and queue them); the shm
//! bridge thread, when enabled, does the same for iceoryx2 and publishes weights there; the
//! calling thread trains (candle blocks, so it stays off the runtime) and publishes each new
//! weights version to a `watch` channel that every subscriber reads.
pub mod assemble;
mod chunks_in;
pub mod counters;
pub mod decoded_budget;
pub mod episodes;
pub mod local_actors;
pub mod rate_limit;
pub mod registry;
pub mod server;
pub mod service;
pub mod shm_bridge;
mod weights_out;

use crate::progress::ProgressRow;
use counters::{ActorTally, Counters};
use registry::IdentityError;
use registry::Registry;
use soap_common::config::TrainConfig;
use soap_proto::chunk::{self, ChunkError, ChunkSpec, DecodedChunk, Expect};
use soap_proto::{RunInfo, TrajectoryChunk, Transport, Weights};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{mpsc, watch};
use tonic::Status;

/// How to serve, besides the config.
#[derive(Clone, Debug)]
pub struct ServeOptions {
    /// Address to listen on (port 0 picks a free one; the bound address goes to
    /// `RUN_DIR/listen.addr` and stdout).
    pub listen: SocketAddr,
    /// Synchronous (reproducible) or asynchronous (throughput) mode.
    pub sync: bool,
    /// Async mode: drop chunks more than this many versions behind.
    pub max_policy_lag: u64,
    /// Async mode: chunks per actor per version, as a multiple of its fair share of an update.
    pub budget_slack: f64,
    /// Actor processes to spawn on this host (shm transport when available).
    pub local_actors: usize,
    /// Envs per local actor (default: the run's envs split evenly).
    pub actor_envs: Option<usize>,
    /// Shared token every actor call must carry.
    pub token: Option<String>,
    /// Status also needs the token (a token is set and `--public-status` is not).
    pub status_needs_token: bool,
    /// Serve iceoryx2 shared memory for actors on this host.
    pub shm: bool,
    /// An actor silent this long is lost.
    pub actor_timeout: Duration,
    /// Sync mode: how long after a version (or its slots) an actor may go without a chunk.
    pub chunk_timeout: Duration,
    /// Inbound chunk size limit (gRPC decoding and shm payloads).
    pub max_chunk_bytes: usize,
    /// Bounded queue of validated chunks waiting for the trainer.
    pub queue_chunks: usize,
    /// TLS certificate and key (PEM) for the gRPC server.
    pub tls: Option<(PathBuf, PathBuf)>,
    /// With TLS: the CA (PEM) local actors verify the learner's certificate with.
    pub local_actor_ca: Option<PathBuf>,
}

/// A validated, decoded chunk on its way to the trainer (its episodes are computed there, by
/// an [`episodes::EpisodeTracker`]).
pub type Inbound = DecodedChunk;

/// The trainer's figures as `Status` shows them.
#[derive(Clone, Debug, Default)]
pub struct Progress {
    /// The last update's row of progress.csv: counters, episode window, losses.
    pub row: ProgressRow,
    /// Checkpoints written.
    pub checkpoints: u64,
    /// Minibatches not stepped on because their loss or gradient was not finite.
    pub skipped_minibatches: u64,
}

/// State shared by the service, the shm bridge and the trainer.
pub struct Shared {
    /// What `GetRunInfo` returns.
    pub info: RunInfo,
    /// The run's config.
    pub config: TrainConfig,
    /// The config as actors receive it.
    pub config_wire: soap_proto::TrainConfig,
    /// Shape checks for chunks.
    pub spec: ChunkSpec,
    /// Shared token, if any.
    pub token: Option<String>,
    /// Actors, their secrets and env slots.
    pub registry: Mutex<Registry>,
    /// Run-wide counters for `Status`, outside the registry lock (the registry counts into
    /// them too).
    pub counters: Arc<Counters>,
    /// Trainer figures.
    pub progress: Mutex<Progress>,
    /// Current weights version.
    pub version: AtomicU64,
    /// Validated chunks → trainer.
    pub chunks: mpsc::Sender<Inbound>,
    /// Capacity of `chunks` (for the queue depth).
    pub queue_capacity: usize,
    /// What decoded chunks waiting for room in `chunks` may hold together.
    pub decoded_budget: decoded_budget::DecodedBudget,
    /// Current weights, read by every subscriber.
    pub weights: watch::Sender<Arc<Weights>>,
    /// Training is over (actors exit).
    pub finished: AtomicBool,
}

/// The sender of an identified chunk: the env slice the chunk covers and the tally its
/// outcome is counted in.
pub struct Identified {
    /// Global index of the slice's first env.
    pub first_env: usize,
    /// Envs in the slice.
    pub n_envs: usize,
    /// The sender's chunk figures.
    pub tally: Arc<ActorTally>,
}

/// Checks that `chunk` comes from the actor it names (its secret, over the transport it
/// registered, with a fresh `seq`) and returns the env slice it covers, in one registry lock;
/// `Ok(None)` for a chunk of a slice its sender has just handed back (dropped and counted as
/// stale, not an error).
pub fn identify(shared: &Shared, chunk: &TrajectoryChunk, via: Transport) -> Result<Option<Identified>, Status> {
    let mut reg = shared.registry.lock().expect("registry lock");
    let checked = reg.check_chunk(
        chunk.actor_id,
        &chunk.secret,
        chunk.seq,
        via,
        chunk.first_env as usize,
        chunk.n_envs as usize,
    );
    match checked {
        Ok((slice, tally)) => Ok(Some(Identified {
            first_env: slice.first,
            n_envs: slice.n,
            tally,
        })),
        Err(IdentityError::StaleSlice(..)) => Ok(None),
        Err(e @ IdentityError::Unknown(_)) => Err(Status::failed_precondition(e.to_string())),
        Err(e @ IdentityError::Forged(_)) => Err(Status::unauthenticated(e.to_string())),
        Err(e @ IdentityError::WrongTransport(..)) => Err(Status::permission_denied(e.to_string())),
        Err(e @ (IdentityError::Replayed { .. } | IdentityError::SeqExhausted(..))) => {
            Err(Status::invalid_argument(e.to_string()))
        }
    }
}

/// Admits `chunk`: its sender is identified (secret, transport, fresh `seq`), then the codec
/// decodes and validates it against the slice it covers and the run's spec, outside the
/// registry lock; every outcome is counted (in atomics, so the lock is taken once, by
/// [`identify`]) and every refusal named. `Ok(None)`: a chunk of a slice its sender just
/// handed back, dropped as stale (see [`identify`]).
pub fn admit(shared: &Shared, chunk: TrajectoryChunk, via: Transport) -> Result<Option<Inbound>, Status> {
    let Some(Identified {
        first_env,
        n_envs,
        tally,
    }) = identify(shared, &chunk, via)?
    else {
        return Ok(None);
    };
    let (id, seq) = (chunk.actor_id, chunk.seq);
    let current = shared.version.load(Ordering::SeqCst);
    let envs = first_env..first_env + n_envs;
    let decoded = chunk::decode(chunk, &shared.spec, &Expect { envs, version: current });
    count(&shared.counters, &tally, current, &decoded);
    decoded
        .map(Some)
        .map_err(|e| Status::invalid_argument(format!("chunk {seq} from actor {id}: {e}")))
}

/// Counts an admitted or refused chunk in the run's counters and its sender's tally (not
/// in the sender's row when it was lost meanwhile).
fn count(counters: &Counters, tally: &ActorTally, current: u64, decoded: &Result<DecodedChunk, ChunkError>) {
    match decoded {
        Ok(d) => {
            let lag = current - d.rollout.version;
            counters.accepted_chunks.incr();
            counters.lag_sum.add(lag);
            if tally.connected() {
                tally.accept(d.rollout.shape.len() as u64, lag);
            }
        }
        Err(_) => {
            counters.rejected_chunks.incr();
            if tally.connected() {
                tally.rejected.incr();
            }
        }
    }
}
