//! The SubscribeWeights handler: each subscriber gets the current weights version, then every
//! newer one, latest wins, until the run announces it is finished.
use super::Shared;
use soap_proto::Weights;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Status;

/// The weights stream one subscriber reads.
pub(super) type WeightsStream = ReceiverStream<Result<Weights, Status>>;

/// Streams the run's weights versions to one subscriber from a task of its own.
pub(super) fn subscribe(shared: &Shared) -> WeightsStream {
    let (tx, rx) = mpsc::channel(2);
    let mut weights = shared.weights.subscribe();
    tokio::spawn(async move {
        loop {
            // Latest wins: a slow subscriber skips versions rather than queueing them. The
            // clone shares the version's safetensors bytes (`Bytes`), it does not copy them.
            let current = weights.borrow_and_update().clone();
            let finished = current.finished;
            if tx.send(Ok(Weights::clone(&current))).await.is_err() || finished {
                break;
            }
            if weights.changed().await.is_err() {
                break;
            }
        }
    });
    ReceiverStream::new(rx)
}
