//! The learner's side of the data plane: one subscriber for every actor's chunks, one
//! publisher of weights, one listener to sleep until a chunk arrives.
//!
//! Nothing here waits on an actor: the subscriber only takes what is queued, and the
//! weights publisher overwrites the oldest sample in a full buffer (safe overflow), so a
//! `kill -9`'d actor that never reads again cannot stall the learner.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use super::config::{ShmConfig, CHUNKS_IN_FLIGHT_PER_ACTOR};
use super::error::{loan_error, publisher_error, ShmError};
use super::services::{self, initial_slice_len, Svc};

/// The learner's handles on one run's services. Dropping it disconnects its subscriber, so
/// actors' next sends fail with [`ShmError::LearnerGone`].
pub struct ShmLearner {
    cfg: ShmConfig,
    prefix: String,
    traj_sub: Subscriber<Svc, [u8], ()>,
    weights_pub: Publisher<Svc, [u8], ()>,
    wake: Listener<Svc>,
    // Dropped last: ports must go before their node.
    node: Node<Svc>,
}

impl std::fmt::Debug for ShmLearner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShmLearner")
            .field("prefix", &self.prefix)
            .finish_non_exhaustive()
    }
}

impl ShmLearner {
    /// Creates the run's services and the learner's ports, before any actor registers, so
    /// an actor that opens them always finds a connected subscriber.
    ///
    /// Ports left behind by a `kill -9`'d learner of the same run are cleaned up first and its
    /// services taken over; a live learner of the run makes this fail with
    /// [`ShmError::RunInUse`].
    pub fn open(cfg: &ShmConfig) -> Result<Self, ShmError> {
        let node = services::node(cfg)?;
        node.try_cleanup_dead_nodes();

        // open_or_create: actors of a killed learner keep the services alive, and a restarted
        // learner must take them over so those actors' publishers connect to it on their next
        // send.
        let traj = services::traj(&node, cfg)?
            .open_or_create()
            .map_err(ShmError::ipc("create the trajectory service (an old one of this run with other limits may still be open by actors: stop them)"))?;
        if traj.dynamic_config().number_of_subscribers() > 0 {
            return Err(ShmError::RunInUse {
                run_id: cfg.run_id.clone(),
            });
        }
        let traj_sub = traj
            .subscriber_builder()
            .buffer_size(CHUNKS_IN_FLIGHT_PER_ACTOR)
            .create()
            .map_err(ShmError::ipc("create the trajectory subscriber"))?;

        let weights = services::weights(&node, cfg)?
            .open_or_create()
            .map_err(ShmError::ipc("create the weights service"))?;
        let weights_pub = weights
            .publisher_builder()
            .max_loaned_samples(1)
            .initial_max_slice_len(initial_slice_len(cfg.max_weights_bytes))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(publisher_error("the weights publisher", &cfg.run_id))?;

        let wake = services::wake(&node, cfg)?
            .open_or_create()
            .map_err(ShmError::ipc("create the wake-up event service"))?
            .listener_builder()
            .create()
            .map_err(ShmError::ipc("create the wake-up listener"))?;

        Ok(Self {
            cfg: cfg.clone(),
            prefix: cfg.service_prefix(),
            traj_sub,
            weights_pub,
            wake,
            node,
        })
    }

    /// `soap/<run_id>`: the prefix actors are told at registration.
    pub fn service_prefix(&self) -> &str {
        &self.prefix
    }

    /// Copies the next queued chunk (from any actor) into `out`, replacing its contents.
    /// Returns `false` without waiting when none is queued.
    pub fn recv_chunk(&self, out: &mut Vec<u8>) -> Result<bool, ShmError> {
        match self.traj_sub.receive().map_err(ShmError::ipc("receive a chunk"))? {
            Some(sample) => {
                out.clear();
                out.extend_from_slice(sample.payload());
                Ok(true)
            }
            None => {
                self.serve_late_joiners();
                Ok(false)
            }
        }
    }

    /// Sleeps until an actor signals a new chunk or `timeout` passes, whichever is first.
    /// Spurious wake-ups are possible; follow it with [`recv_chunk`](Self::recv_chunk) in a loop.
    pub fn wait(&self, timeout: Duration) -> Result<(), ShmError> {
        self.serve_late_joiners();
        self.wake
            .timed_wait(|_| {}, timeout)
            .map_err(ShmError::ipc("wait for a wake-up event"))?;
        Ok(())
    }

    /// Publishes a weights payload to every connected actor without waiting for any of them.
    /// An actor's buffer keeps only the newest versions. An actor that connects later gets
    /// the last published payload at the learner's next [`wait`](Self::wait),
    /// [`cleanup_dead_nodes`](Self::cleanup_dead_nodes) or empty
    /// [`recv_chunk`](Self::recv_chunk), or with the next publish.
    pub fn publish_weights(&self, bytes: &[u8]) -> Result<(), ShmError> {
        ShmError::check_len("weights", bytes.len(), self.cfg.max_weights_bytes)?;
        let sample = self
            .weights_pub
            .loan_slice_uninit(bytes.len())
            .map_err(loan_error("a weights sample"))?;
        sample
            .write_from_slice(bytes)
            .send()
            .map_err(ShmError::ipc("publish weights"))?;
        Ok(())
    }

    /// Removes the ports of dead processes (e.g. `kill -9`'d actors) from the run's services
    /// so their slots can be reused, and hands the current weights to actors that joined
    /// since the last publish. Call it periodically (every second or so). Returns how many
    /// dead nodes were cleaned up.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        let state = self.node.try_cleanup_dead_nodes();
        self.serve_late_joiners();
        state.cleanups
    }

    /// Connects the learner's ports to actors that joined since the last call. Weights
    /// history reaches a new subscriber only when the publisher updates its connections,
    /// which iceoryx2 does by itself only on the next publish. The subscriber side matters
    /// for actors that exit right after sending: iceoryx2 keeps a departed publisher's
    /// queued chunks only for subscribers that had connected to it.
    fn serve_late_joiners(&self) {
        // A failure concerns one new actor's connection; it is retried on the next call.
        let _ = self.weights_pub.update_connections();
        let _ = self.traj_sub.update_connections();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Another process of the same user must not be able to publish weights (forged weights or
    /// `finished`) or read every actor's chunks while the learner runs.
    #[test]
    fn a_second_weights_publisher_or_chunk_reader_is_refused() {
        let cfg = ShmConfig::new(format!("second-opener-{}", std::process::id()));
        let learner = ShmLearner::open(&cfg).expect("learner");
        let node = services::node(&cfg).unwrap();
        let weights = services::weights(&node, &cfg).unwrap().open().expect("open weights");
        assert!(
            weights.publisher_builder().create().is_err(),
            "a second weights publisher was admitted"
        );
        let traj = services::traj(&node, &cfg).unwrap().open().expect("open traj");
        assert!(
            traj.subscriber_builder().create().is_err(),
            "a second chunk subscriber was admitted"
        );
        let wake = services::wake(&node, &cfg).unwrap().open().expect("open wake");
        assert!(wake.listener_builder().create().is_err(), "a second listener");
        assert!(matches!(ShmLearner::open(&cfg), Err(ShmError::RunInUse { .. })));
        drop(learner);
    }
}
