//! The inbound leg of a [`Link`]: weights versions from the learner, latest wins, over a gRPC
//! server stream watched by a task or polled from shared memory.
use super::{failure_error, status_failure, Failure, Link};
use anyhow::{anyhow, Context, Result};
use prost::Message;
use soap_proto::client::Client;
use soap_proto::{Weights, WeightsRequest};
use std::sync::Arc;
use std::time::Duration;
use tokio::runtime::Runtime;
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// How often a shared-memory link looks for new weights while waiting.
const SHM_POLL: Duration = Duration::from_micros(200);

/// Subscribes `actor_id` to the weights stream in a task that keeps only the newest version in
/// the returned watch; the stream's end, or the learner's refusal, is recorded in `failure`.
pub(super) fn spawn_receiver(
    rt: &Runtime,
    client: &Client,
    actor_id: u64,
    failure: &Failure,
) -> (watch::Receiver<Option<Arc<Weights>>>, JoinHandle<()>) {
    let (weights_tx, weights_rx) = watch::channel(None);
    let mut down = client.clone();
    let failure = Arc::clone(failure);
    let task = rt.spawn(async move {
        let msg = match down.subscribe_weights(WeightsRequest { actor_id }).await {
            Ok(stream) => {
                let mut stream = stream.into_inner();
                loop {
                    match stream.message().await {
                        Ok(Some(w)) => {
                            let finished = w.finished;
                            let _ = weights_tx.send(Some(Arc::new(w)));
                            if finished {
                                return;
                            }
                        }
                        Ok(None) => break ("the learner closed the weights stream".to_string(), None),
                        Err(s) => break status_failure("weights stream", &s),
                    }
                }
            }
            Err(s) => status_failure("weights subscription", &s),
        };
        failure.lock().expect("failure lock").get_or_insert(msg);
    });
    (weights_rx, task)
}

impl Link {
    /// The newest weights not yet returned, if any.
    pub fn latest_weights(&mut self) -> Result<Option<Arc<Weights>>> {
        match self {
            Link::Grpc { weights, failure, .. } => {
                if weights.has_changed().unwrap_or(false) {
                    return Ok(weights.borrow_and_update().clone());
                }
                if failure.lock().expect("failure lock").is_some() {
                    return Err(failure_error(failure));
                }
                Ok(None)
            }
            Link::Shm { shm, buf } => {
                if !shm.latest_weights(buf).context("shared-memory weights")? {
                    return Ok(None);
                }
                let w = Weights::decode(buf.as_slice()).map_err(|e| anyhow!("undecodable weights over shm: {e}"))?;
                Ok(Some(Arc::new(w)))
            }
        }
    }

    /// Waits up to `timeout` for new weights to arrive (returns early when they do).
    pub fn wait_weights(&mut self, rt: &Runtime, timeout: Duration) {
        match self {
            Link::Grpc { weights, .. } => {
                let arrived = rt.block_on(async { tokio::time::timeout(timeout, weights.changed()).await });
                if matches!(arrived, Ok(Ok(()))) {
                    // `changed` marked the new value seen; unmark it so `latest_weights` returns
                    // it (once: a timeout must not hand the same weights back again).
                    weights.mark_changed();
                }
            }
            Link::Shm { .. } => std::thread::sleep(SHM_POLL.min(timeout)),
        }
    }
}
