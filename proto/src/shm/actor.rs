//! An actor's side of the data plane: a publisher of trajectory chunks, a notifier that
//! wakes the learner, and a subscriber of weights.
//!
//! Two iceoryx2 behaviours shape it. A sample sent while no subscriber is connected is
//! dropped without an error, so `open` waits until the learner's subscriber is visible and
//! `send_chunk` treats "delivered to nobody" as [`ShmError::LearnerGone`]. And a publisher
//! that retries on a full buffer would wait forever for a `kill -9`'d learner, so every
//! retry is bounded by [`ShmConfig::send_timeout`].

use std::thread;
use std::time::{Duration, Instant};

use iceoryx2::port::notifier::{Notifier, NotifierCreateError};
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::{Subscriber, SubscriberCreateError};
use iceoryx2::port::{BackpressureAction, BackpressureInfo, SendError};
use iceoryx2::prelude::*;
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;

use super::config::ShmConfig;
use super::error::{loan_error, publisher_error, ShmError};
use super::services::{self, initial_slice_len, Channel, Svc, WEIGHTS_BUFFER};

/// How often `open` looks for the learner's subscriber while it waits.
const CONNECT_POLL: Duration = Duration::from_millis(5);
/// How long `send_chunk` pauses before sending a chunk again that reached nobody.
const RESEND_PAUSE: Duration = Duration::from_micros(50);

/// An actor's handles on the learner's services for one run.
pub struct ShmActor {
    cfg: ShmConfig,
    traj: PubSubFactory<Svc, [u8], ()>,
    traj_pub: Publisher<Svc, [u8], ()>,
    wake: Notifier<Svc>,
    weights_sub: Subscriber<Svc, [u8], ()>,
    // Dropped last: ports must go before their node.
    node: Node<Svc>,
}

impl std::fmt::Debug for ShmActor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShmActor")
            .field("run_id", &self.cfg.run_id)
            .finish_non_exhaustive()
    }
}

impl ShmActor {
    /// Opens the learner's services for `cfg.run_id` (never creates them) and waits up to
    /// `cfg.connect_timeout` for the learner's subscriber, so that no chunk is sent into
    /// the void. Fails with [`ShmError::RunNotFound`] when the services are not on this host
    /// (another host or IPC namespace): the actor then uses gRPC.
    pub fn open(cfg: &ShmConfig) -> Result<Self, ShmError> {
        let node = services::node(cfg)?;
        let not_found = |channel: Channel| ShmError::RunNotFound {
            run_id: cfg.run_id.clone(),
            service: channel.name(cfg),
        };

        let full = || ShmError::TooManyActors {
            run_id: cfg.run_id.clone(),
        };
        let open_error = |channel: Channel, what: &'static str| {
            move |e: PublishSubscribeOpenError| match e {
                PublishSubscribeOpenError::DoesNotExist => not_found(channel),
                PublishSubscribeOpenError::ExceedsMaxNumberOfNodes => full(),
                e => ShmError::ipc(what)(e),
            }
        };

        let traj = services::traj(&node, cfg)?
            .open()
            .map_err(open_error(Channel::Traj, "open the trajectory service"))?;
        let timeout = cfg.send_timeout;
        let traj_pub = traj
            .publisher_builder()
            .max_loaned_samples(1)
            .initial_max_slice_len(initial_slice_len(cfg.max_chunk_bytes))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &BackpressureInfo| {
                if info.elapsed_time < timeout {
                    BackpressureAction::Retry
                } else {
                    BackpressureAction::DiscardDataAndFail
                }
            })
            .create()
            .map_err(publisher_error("the trajectory publisher", &cfg.run_id))?;

        let wake = services::wake(&node, cfg)?
            .open()
            .map_err(|e| match e {
                EventOpenError::DoesNotExist => not_found(Channel::Wake),
                EventOpenError::ExceedsMaxNumberOfNodes => full(),
                e => ShmError::ipc("open the wake-up event service")(e),
            })?
            .notifier_builder()
            .create()
            .map_err(|e| match e {
                NotifierCreateError::ExceedsMaxSupportedNotifiers => full(),
                e => ShmError::ipc("create the wake-up notifier")(e),
            })?;

        let weights_sub = services::weights(&node, cfg)?
            .open()
            .map_err(open_error(Channel::Weights, "open the weights service"))?
            .subscriber_builder()
            .buffer_size(WEIGHTS_BUFFER)
            .history_request(1)
            .create()
            .map_err(|e| match e {
                SubscriberCreateError::ExceedsMaxSupportedSubscribers => full(),
                e => ShmError::ipc("create the weights subscriber")(e),
            })?;

        let actor = Self {
            cfg: cfg.clone(),
            traj,
            traj_pub,
            wake,
            weights_sub,
            node,
        };
        actor.wait_for_learner()?;
        Ok(actor)
    }

    /// The handshake: the learner creates its subscriber a moment after the services.
    fn wait_for_learner(&self) -> Result<(), ShmError> {
        let deadline = Instant::now() + self.cfg.connect_timeout;
        while !self.learner_connected() {
            if Instant::now() >= deadline {
                return Err(ShmError::LearnerGone {
                    run_id: self.cfg.run_id.clone(),
                });
            }
            thread::sleep(CONNECT_POLL);
        }
        Ok(())
    }

    /// A dead learner's subscriber stays registered until someone cleans it up; doing it
    /// here lets the next send report [`ShmError::LearnerGone`] at once.
    fn timed_out(&self) -> ShmError {
        self.node.try_cleanup_dead_nodes();
        ShmError::DeliveryTimeout {
            timeout: self.cfg.send_timeout,
        }
    }

    fn learner_connected(&self) -> bool {
        self.traj.dynamic_config().number_of_subscribers() > 0
    }

    /// Sends one chunk to the learner and wakes it. Blocks while the learner's buffer for
    /// this actor is full, about `send_timeout` at most, then fails with
    /// [`ShmError::DeliveryTimeout`] (the chunk was not delivered). Fails with
    /// [`ShmError::LearnerGone`] when no learner is connected (the chunk was not delivered)
    /// and with [`ShmError::TooLarge`] above `max_chunk_bytes`.
    pub fn send_chunk(&self, bytes: &[u8]) -> Result<(), ShmError> {
        ShmError::check_len("trajectory chunk", bytes.len(), self.cfg.max_chunk_bytes)?;
        let deadline = Instant::now() + self.cfg.send_timeout;
        loop {
            if !self.learner_connected() {
                return Err(ShmError::LearnerGone {
                    run_id: self.cfg.run_id.clone(),
                });
            }
            let sample = self
                .traj_pub
                .loan_slice_uninit(bytes.len())
                .map_err(loan_error("a trajectory chunk"))?;
            match sample.write_from_slice(bytes).send() {
                Ok(0) => {}
                Ok(_) => break,
                Err(SendError::UnableToDeliver) => return Err(self.timed_out()),
                Err(e) => return Err(ShmError::ipc("send a trajectory chunk")(e)),
            }
            // Delivered to nobody although the learner is connected: iceoryx2 drops the
            // sample when the learner has just drained its queue but the publisher has not
            // yet reclaimed the returned chunks. The next send reclaims them first.
            if Instant::now() >= deadline {
                return Err(self.timed_out());
            }
            thread::sleep(RESEND_PAUSE);
        }
        self.wake.notify().map_err(ShmError::ipc("wake the learner"))?;
        Ok(())
    }

    /// Copies the newest weights received since the last call into `out` (replacing its
    /// contents), dropping older ones. Returns `false` without waiting when none arrived.
    pub fn latest_weights(&self, out: &mut Vec<u8>) -> Result<bool, ShmError> {
        let mut got = false;
        while let Some(sample) = self.weights_sub.receive().map_err(ShmError::ipc("receive weights"))? {
            out.clear();
            out.extend_from_slice(sample.payload());
            got = true;
        }
        Ok(got)
    }
}
