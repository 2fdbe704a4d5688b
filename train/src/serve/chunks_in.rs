//! The StreamTrajectories handler: each chunk of an actor's stream is checked and decoded
//! ([`admit`]), then queued for the training thread. The queue is bounded, so a fast actor is
//! slowed by backpressure, not buffered without limit.
use super::service::MAX_ACTOR_ENVS;
use super::{admit, Shared};
use soap_proto::{StreamSummary, TrajectoryChunk, Transport};
use tonic::{Status, Streaming};

/// Admits and queues the chunks of one stream until the actor closes it; the summary counts
/// those queued.
pub(super) async fn receive(shared: &Shared, mut stream: Streaming<TrajectoryChunk>) -> Result<StreamSummary, Status> {
    let mut accepted = 0;
    loop {
        let chunk = match stream.message().await {
            Ok(Some(chunk)) => chunk,
            Ok(None) => return Ok(StreamSummary { accepted }),
            Err(status) => {
                // Undecodable or over the size limit: refused before any of it was used.
                shared.counters.rejected_chunks.incr();
                // tonic reports an oversized message as OutOfRange; gRPC's code for a
                // message over the receiver's limit is RESOURCE_EXHAUSTED.
                if status.code() == tonic::Code::OutOfRange {
                    return Err(Status::resource_exhausted(format!(
                        "chunk refused: {}",
                        status.message()
                    )));
                }
                return Err(status);
            }
        };
        // Room for its decoded form among the chunks waiting for the queue, before decoding.
        let held = shared
            .decoded_budget
            .reserve(&shared.spec, &chunk, MAX_ACTOR_ENVS)
            .await
            .ok_or_else(|| Status::unavailable("the learner is shutting down"))?;
        // None: a chunk of a slice its sender just handed back, dropped and counted.
        let Some(inbound) = admit(shared, chunk, Transport::Grpc)? else {
            continue;
        };
        shared
            .chunks
            .send(inbound)
            .await
            .map_err(|_| Status::unavailable("the learner is shutting down"))?;
        // Queued: the queue's capacity bounds it from here.
        drop(held);
        accepted += 1;
    }
}
