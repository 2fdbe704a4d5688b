//! The three iceoryx2 services of a run and the one place their settings are defined.
//!
//! - `soap/<run>/traj`: `[u8]` chunks, one publisher per actor, one learner subscriber (and
//!   no other: iceoryx2 refuses a second one).
//!   Publishers retry while the learner's buffer is full (no silent loss), bounded by
//!   [`ShmConfig::send_timeout`](super::ShmConfig::send_timeout).
//! - `soap/<run>/weights`: `[u8]` weights, one learner publisher (the only one iceoryx2
//!   admits, so no other process can forge weights), one subscriber per actor,
//!   history 1 so a late joiner gets the current version, safe overflow so a dead actor's full
//!   buffer never blocks the learner (latest wins).
//! - `soap/<run>/wake`: an event an actor notifies after each chunk, so the learner sleeps in
//!   `wait` instead of polling.
//!
//! The learner creates these (or, after a restart, takes them over) and the actors only
//! open them, both through the same builder functions, because iceoryx2 refuses to open a
//! service whose settings differ.

use std::sync::Once;

use iceoryx2::prelude::*;
use iceoryx2::service::builder::{event, publish_subscribe};

use super::config::{ShmConfig, CHUNKS_IN_FLIGHT_PER_ACTOR};
use super::error::ShmError;

/// The iceoryx2 service flavour: inter-process, with thread-safe ports so that the learner
/// and actor handles can move to a dedicated transport thread.
pub(crate) type Svc = ipc_threadsafe::Service;

/// Weights samples an actor's subscriber buffers; older ones are overwritten (latest wins).
pub(crate) const WEIGHTS_BUFFER: usize = 2;

/// The three services of a run.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Channel {
    /// Trajectory chunks, actors to learner.
    Traj,
    /// Weights, learner to actors.
    Weights,
    /// Wake-up event, actors to learner.
    Wake,
}

impl Channel {
    /// The service name, `soap/<run_id>/<channel>`.
    pub(crate) fn name(self, cfg: &ShmConfig) -> String {
        let leaf = match self {
            Channel::Traj => "traj",
            Channel::Weights => "weights",
            Channel::Wake => "wake",
        };
        format!("{}/{leaf}", cfg.service_prefix())
    }

    fn service_name(self, cfg: &ShmConfig) -> Result<ServiceName, ShmError> {
        ServiceName::new(&self.name(cfg)).map_err(ShmError::ipc("name a service"))
    }
}

/// Creates a node after quieting iceoryx2's logger. The node does not install signal
/// handlers: SIGINT/SIGTERM belong to the binaries' own shutdown logic.
pub(crate) fn node(cfg: &ShmConfig) -> Result<Node<Svc>, ShmError> {
    cfg.validate()?;
    quiet_logs();
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(ShmError::ipc("create a node (is /dev/shm writable?)"))
}

/// iceoryx2 logs at info and warns once per process that it found no config file; runs
/// only need its errors. `IOX2_LOG_LEVEL` still overrides this.
fn quiet_logs() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

/// The trajectory service builder, identical for creator and opener.
pub(crate) fn traj(node: &Node<Svc>, cfg: &ShmConfig) -> Result<publish_subscribe::Builder<[u8], (), Svc>, ShmError> {
    Ok(node
        .service_builder(&Channel::Traj.service_name(cfg)?)
        .publish_subscribe::<[u8]>()
        .enable_safe_overflow(false)
        .history_size(0)
        .subscriber_max_buffer_size(CHUNKS_IN_FLIGHT_PER_ACTOR)
        .subscriber_max_borrowed_samples(1)
        .max_publishers(cfg.port_limit())
        // The learner alone reads chunks: another reader would see every actor's data.
        .max_subscribers(1)
        .max_nodes(cfg.port_limit() + 1))
}

/// The weights service builder, identical for creator and opener.
pub(crate) fn weights(
    node: &Node<Svc>,
    cfg: &ShmConfig,
) -> Result<publish_subscribe::Builder<[u8], (), Svc>, ShmError> {
    Ok(node
        .service_builder(&Channel::Weights.service_name(cfg)?)
        .publish_subscribe::<[u8]>()
        .enable_safe_overflow(true)
        .history_size(1)
        .subscriber_max_buffer_size(WEIGHTS_BUFFER)
        .subscriber_max_borrowed_samples(1)
        // The learner alone publishes: a second publisher could forge weights or `finished`.
        .max_publishers(1)
        .max_subscribers(cfg.port_limit())
        .max_nodes(cfg.port_limit() + 1))
}

/// The wake-up event service builder, identical for creator and opener.
pub(crate) fn wake(node: &Node<Svc>, cfg: &ShmConfig) -> Result<event::Builder<Svc>, ShmError> {
    Ok(node
        .service_builder(&Channel::Wake.service_name(cfg)?)
        .event()
        .max_notifiers(cfg.port_limit())
        .max_listeners(1)
        .max_nodes(cfg.port_limit() + 1))
}

/// The slice length a publisher's data segment is first sized for. Segments grow by powers
/// of two when a larger payload is loaned, so a run with small chunks never reserves the
/// configured maximum in /dev/shm.
pub(crate) fn initial_slice_len(max: usize) -> usize {
    max.min(64 << 10)
}
