//! The learner's end of the shared-memory data plane: a thread that owns the iceoryx2 ports
//! (they are not `Send`), feeds arriving chunks through the same validation as gRPC ones and
//! republishes every new weights version for actors on this host.
//!
//! Payloads are the protobuf encodings of `TrajectoryChunk` and `Weights`, so both transports
//! carry the same bytes and one validator guards both. A chunk that fails is dropped and
//! counted (there is no caller to return an error to); the actor sees the count in `Status`.
use super::{admit, Shared};
use anyhow::{Context, Result};
use prost::Message;
use soap_proto::shm::{ShmConfig, ShmLearner};
use soap_proto::{TrajectoryChunk, Transport};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use tokio_util::sync::CancellationToken;

/// How long the thread sleeps waiting for a chunk's wake-up event before it checks for new
/// weights: in sync mode every update waits for this hand-off, so it is short.
const POLL: Duration = Duration::from_micros(500);
/// How often dead actors' ports are reclaimed (a `kill -9`'d actor leaves them behind).
const CLEANUP_EVERY: Duration = Duration::from_secs(1);

/// The running bridge; dropping it stops the thread.
pub struct ShmBridge {
    stop: CancellationToken,
    thread: Option<JoinHandle<()>>,
}

/// Creates the run's services (before any actor can register) and starts the thread.
pub fn start(shared: Arc<Shared>) -> Result<ShmBridge> {
    let cfg = ShmConfig::for_run(shared.info.run_id.clone(), shared.info.max_chunk_bytes as usize);
    let stop = CancellationToken::new();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let thread_stop = stop.clone();
    let thread = std::thread::Builder::new()
        .name("learner-shm".into())
        .spawn(move || match ShmLearner::open(&cfg) {
            Ok(learner) => {
                let _ = ready_tx.send(Ok(()));
                bridge(&learner, &shared, &thread_stop);
            }
            Err(e) => {
                let _ = ready_tx.send(Err(e));
            }
        })
        .context("cannot start the shm thread")?;
    ready_rx
        .recv()
        .context("the shm thread died while starting")?
        .context("cannot open the shared-memory services (use --no-shm to serve gRPC only)")?;
    Ok(ShmBridge {
        stop,
        thread: Some(thread),
    })
}

impl Drop for ShmBridge {
    fn drop(&mut self) {
        self.stop.cancel();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The thread's loop until `stop` is cancelled (it polls: iceoryx2 waits are not async).
fn bridge(learner: &ShmLearner, shared: &Shared, stop: &CancellationToken) {
    let mut weights = shared.weights.subscribe();
    let mut buf = Vec::new();
    let mut last_cleanup = Instant::now();
    publish(learner, &weights.borrow_and_update());
    while !stop.is_cancelled() {
        if let Err(e) = learner.wait(POLL) {
            tracing::warn!("shm wait failed: {e}");
            std::thread::sleep(POLL);
        }
        loop {
            match learner.recv_chunk(&mut buf) {
                Ok(true) => deliver(shared, &buf),
                Ok(false) => break,
                Err(e) => {
                    tracing::warn!("shm receive failed: {e}");
                    break;
                }
            }
        }
        if weights.has_changed().unwrap_or(false) {
            let w = weights.borrow_and_update().clone();
            publish(learner, &w);
        }
        if last_cleanup.elapsed() > CLEANUP_EVERY {
            learner.cleanup_dead_nodes();
            last_cleanup = Instant::now();
        }
    }
}

/// Decodes, validates and queues one chunk; refusals are counted by [`admit`]. The size limit
/// is enforced here too: the actor's own check is on the actor's side of the trust boundary.
fn deliver(shared: &Shared, bytes: &[u8]) {
    if bytes.len() as u64 > shared.info.max_chunk_bytes {
        shared.counters.rejected_chunks.incr();
        return;
    }
    let chunk = match TrajectoryChunk::decode(bytes) {
        Ok(c) => c,
        Err(_) => {
            shared.counters.rejected_chunks.incr();
            return;
        }
    };
    if let Ok(Some(inbound)) = admit(shared, chunk, Transport::Shm) {
        // Blocks while the trainer's queue is full: backpressure reaches the actors' sends.
        let _ = shared.chunks.blocking_send(inbound);
    }
}

fn publish(learner: &ShmLearner, weights: &soap_proto::Weights) {
    if let Err(e) = learner.publish_weights(&weights.encode_to_vec()) {
        tracing::warn!("cannot publish weights over shm: {e}");
    }
}
