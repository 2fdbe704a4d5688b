//! An actor's data plane to the learner: chunks out ([`chunks_out`]), weights in
//! ([`weights_in`]), over gRPC streams or over iceoryx2 shared memory. Both carry the same
//! protobuf messages, so the session above does not know which one it uses.
mod chunks_out;
mod weights_in;

use soap_proto::client::Client;
use soap_proto::shm::ShmActor;
use soap_proto::{TrajectoryChunk, Weights};
use std::sync::{Arc, Mutex};
use tokio::runtime::Runtime;
use tokio::sync::{mpsc, watch};
use tokio::task::JoinHandle;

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
        let (chunks, send_task) = chunks_out::spawn_sender(rt, client, &failure);
        let (weights, recv_task) = weights_in::spawn_receiver(rt, client, actor_id, &failure);
        Link::Grpc {
            chunks,
            weights,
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

/// A stream's refusal by the learner, named by `what`, with its status code.
fn status_failure(what: &str, s: &tonic::Status) -> (String, Option<tonic::Code>) {
    (format!("{what}: {} ({:?})", s.message(), s.code()), Some(s.code()))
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
