//! The outbound leg of a [`Link`]: trajectory chunks to the learner, over a gRPC client stream
//! fed from a bounded queue, or straight into shared memory.
use super::{failure_error, status_failure, Failure, Link};
use anyhow::{Context, Result};
use prost::Message;
use soap_proto::client::Client;
use soap_proto::TrajectoryChunk;
use std::sync::Arc;
use tokio::runtime::Runtime;
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tokio_stream::wrappers::ReceiverStream;

/// Chunks queued for the gRPC stream: a little slack so acting overlaps sending.
const GRPC_QUEUE: usize = 2;

/// Opens the trajectory stream in a task fed by the returned queue; the stream's end, or the
/// learner's refusal, is recorded in `failure`.
pub(super) fn spawn_sender(
    rt: &Runtime,
    client: &Client,
    failure: &Failure,
) -> (mpsc::Sender<TrajectoryChunk>, JoinHandle<()>) {
    let (chunk_tx, chunk_rx) = mpsc::channel(GRPC_QUEUE);
    let mut up = client.clone();
    let failure = Arc::clone(failure);
    let task = rt.spawn(async move {
        let outcome = up.stream_trajectories(ReceiverStream::new(chunk_rx)).await;
        let msg = match outcome {
            Ok(_) => ("the learner closed the trajectory stream".to_string(), None),
            Err(s) => status_failure("trajectory stream", &s),
        };
        failure.lock().expect("failure lock").get_or_insert(msg);
    });
    (chunk_tx, task)
}

impl Link {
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
}
