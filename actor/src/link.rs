//! An actor's data plane to the learner: chunks out, weights in, over gRPC streams or over
//! iceoryx2 shared memory. Both carry the same protobuf messages, so the session above does
//! not know which one it uses.
use anyhow::{anyhow, Context, Result};
use prost::Message;
use soap_proto::client::Client;
use soap_proto::shm::ShmActor;
use soap_proto::{TrajectoryChunk, Weights, WeightsRequest};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::runtime::Runtime;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;
use tokio_stream::wrappers::ReceiverStream;

/// Chunks queued for the gRPC stream: a little slack so acting overlaps sending.
const GRPC_QUEUE: usize = 2;
/// How often a shared-memory link looks for new weights while waiting.
const SHM_POLL: Duration = Duration::from_micros(200);

/// The first failure of a background stream, for the session to report, with the learner's
/// status code when it refused.
type Failure = Arc<Mutex<Option<(String, Option<tonic::Code>)>>>;

/// The learner refused a stream for a reason retrying cannot fix (the chunks are invalid, the
/// token or the transport wrong): the session ends for good.
#[derive(Debug)]
pub struct Refused(pub String);

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refused {}

/// One session's data plane.
pub enum Link {
    /// gRPC: a client stream of chunks and a server stream of weights, each in a task.
    Grpc {
        chunks: mpsc::Sender<TrajectoryChunk>,
        weights: watch::Receiver<Option<Arc<Weights>>>,
        failure: Failure,
        tasks: Vec<JoinHandle<()>>,
    },
    /// Shared memory on the learner's host.
    Shm { shm: Box<ShmActor>, buf: Vec<u8> },
}

impl Link {
    /// Opens both gRPC streams for `actor_id`.
    pub fn grpc(rt: &Runtime, client: &Client, actor_id: u64) -> Self {
        let failure: Failure = Arc::default();
        let (chunk_tx, chunk_rx) = mpsc::channel(GRPC_QUEUE);
        let (weights_tx, weights_rx) = watch::channel(None);
        let mut up = client.clone();
        let fail_up = Arc::clone(&failure);
        let send_task = rt.spawn(async move {
            let outcome = up.stream_trajectories(ReceiverStream::new(chunk_rx)).await;
            let msg = match outcome {
                Ok(_) => ("the learner closed the trajectory stream".to_string(), None),
                Err(s) => (
                    format!("trajectory stream: {} ({:?})", s.message(), s.code()),
                    Some(s.code()),
                ),
            };
            fail_up.lock().expect("failure lock").get_or_insert(msg);
        });
        let mut down = client.clone();
        let fail_down = Arc::clone(&failure);
        let recv_task = rt.spawn(async move {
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
                            Err(s) => {
                                break (
                                    format!("weights stream: {} ({:?})", s.message(), s.code()),
                                    Some(s.code()),
                                )
                            }
                        }
                    }
                }
                Err(s) => (
                    format!("weights subscription: {} ({:?})", s.message(), s.code()),
                    Some(s.code()),
                ),
            };
            fail_down.lock().expect("failure lock").get_or_insert(msg);
        });
        Link::Grpc {
            chunks: chunk_tx,
            weights: weights_rx,
            failure,
            tasks: vec![send_task, recv_task],
        }
    }

    /// Uses an opened shared-memory connection.
    pub fn shm(shm: ShmActor) -> Self {
        Link::Shm {
            shm: Box::new(shm),
            buf: Vec::new(),
        }
    }

    /// Sends one chunk (waits while the learner applies backpressure).
    pub fn send(&mut self, rt: &Runtime, chunk: TrajectoryChunk) -> Result<()> {
        match self {
            Link::Grpc { chunks, failure, .. } => {
                if rt.block_on(chunks.send(chunk)).is_err() {
                    return Err(failure_error(failure));
                }
                Ok(())
            }
            Link::Shm { shm, .. } => shm.send_chunk(&chunk.encode_to_vec()).context("shared-memory send"),
        }
    }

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

impl Drop for Link {
    fn drop(&mut self) {
        if let Link::Grpc { tasks, .. } = self {
            for t in tasks {
                t.abort();
            }
        }
    }
}

/// The stream's failure as an error: [`Refused`] when the learner's code says retrying cannot
/// help (as for unary calls), else a plain error the session retries.
fn failure_error(failure: &Failure) -> anyhow::Error {
    use tonic::Code;
    let (message, code) = failure
        .lock()
        .expect("failure lock")
        .clone()
        .unwrap_or_else(|| ("the gRPC streams ended".to_string(), None));
    match code {
        Some(Code::InvalidArgument | Code::Unauthenticated | Code::PermissionDenied | Code::OutOfRange) => {
            anyhow::Error::new(Refused(message))
        }
        _ => anyhow::anyhow!(message),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stream the learner refused for good (bad chunks, wrong token or transport) is final;
    /// one it dropped or could not serve now is retried.
    #[test]
    fn refusals_retrying_cannot_fix_are_final() {
        use tonic::Code;
        for (code, refused) in [
            (Some(Code::InvalidArgument), true),
            (Some(Code::Unauthenticated), true),
            (Some(Code::PermissionDenied), true),
            (Some(Code::OutOfRange), true),
            (Some(Code::Unavailable), false),
            (Some(Code::FailedPrecondition), false),
            (None, false),
        ] {
            let failure: Failure = Arc::new(Mutex::new(Some(("trajectory stream: no".into(), code))));
            let error = failure_error(&failure);
            assert_eq!(error.downcast_ref::<Refused>().is_some(), refused, "{code:?}");
            assert!(error.to_string().contains("trajectory stream"));
        }
    }
}
