//! Errors of the shared-memory data plane.
//!
//! Every message says what to do next, because the caller (an actor or the learner's
//! transport thread) usually reacts by falling back to gRPC, re-registering, or telling the
//! operator to enlarge `/dev/shm`.

use std::time::Duration;

use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::LoanError;

/// A boxed iceoryx2 error: its many error enums differ per call, and callers only need the
/// message, so they are kept as the `source` of one variant.
pub type IceoryxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// What can go wrong on the iceoryx2 data plane.
#[derive(Debug, thiserror::Error)]
pub enum ShmError {
    /// The configuration cannot describe a usable set of services.
    #[error("invalid shared-memory config: {0}")]
    InvalidConfig(String),

    /// The learner's services for this run do not exist on this host: the actor runs on
    /// another host or in another IPC namespace, or the learner has not started yet.
    #[error(
        "no shared-memory service `{service}` for run `{run_id}` on this host \
         (other host or IPC namespace, or the learner is not up yet): use the gRPC transport"
    )]
    RunNotFound {
        /// The run the actor was told about at registration.
        run_id: String,
        /// The service that could not be opened.
        service: String,
    },

    /// Another live learner already serves this run on this host.
    #[error(
        "shared-memory services for run `{run_id}` already exist and their owner is alive: \
         stop the other learner or use a different run id"
    )]
    RunInUse {
        /// The run id that is taken.
        run_id: String,
    },

    /// No learner subscriber is connected, so a sample would be dropped silently.
    #[error(
        "the learner's trajectory subscriber for run `{run_id}` is not connected \
         (the learner exited or was restarted): re-register over gRPC"
    )]
    LearnerGone {
        /// The run whose learner went away.
        run_id: String,
    },

    /// The learner did not make room in its buffer in time; it is probably dead or stuck.
    /// The chunk was not delivered; the caller may send it again.
    #[error(
        "the learner did not accept the chunk within {timeout:?} (dead or stalled learner): \
         re-register over gRPC or retry later"
    )]
    DeliveryTimeout {
        /// The configured send timeout.
        timeout: Duration,
    },

    /// The run already has as many actors as its services were created for (`max_actors`
    /// plus a few spares for restarts).
    #[error(
        "run `{run_id}` already has the most actors its shared-memory services allow: start \
         the learner with a larger max_actors, wait for its dead-node cleanup, or use gRPC"
    )]
    TooManyActors {
        /// The full run.
        run_id: String,
    },

    /// A payload exceeds the size the services were created for.
    #[error("{what} of {len} bytes exceeds the configured limit of {max} bytes: split it or raise the limit")]
    TooLarge {
        /// "trajectory chunk" or "weights".
        what: &'static str,
        /// The payload size.
        len: usize,
        /// The configured maximum.
        max: usize,
    },

    /// Shared memory could not be allocated. In containers `/dev/shm` is 64 MB by default.
    #[error(
        "could not allocate shared memory for {what} (is /dev/shm large enough? containers \
         default to 64 MB: use `docker run --shm-size=1g`, compose `shm_size: 1g`, or a larger \
         memory-backed emptyDir on Kubernetes; or lower the chunk/weights limits): {source}"
    )]
    SharedMemoryExhausted {
        /// Which allocation failed.
        what: &'static str,
        /// The iceoryx2 error.
        #[source]
        source: IceoryxError,
    },

    /// Any other iceoryx2 failure, with the step that failed.
    #[error("iceoryx2 failed to {what}: {source}")]
    Iceoryx {
        /// The step that failed, e.g. "create the trajectory subscriber".
        what: &'static str,
        /// The iceoryx2 error.
        #[source]
        source: IceoryxError,
    },
}

impl ShmError {
    /// Refuses a payload above the limit the services were sized for, before it is copied.
    pub(crate) fn check_len(what: &'static str, len: usize, max: usize) -> Result<(), Self> {
        if len > max {
            return Err(ShmError::TooLarge { what, len, max });
        }
        Ok(())
    }

    /// Wraps an iceoryx2 error with the step that failed; used as `.map_err(ShmError::ipc("..."))`.
    pub(crate) fn ipc<E>(what: &'static str) -> impl FnOnce(E) -> Self
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        move |e| ShmError::Iceoryx {
            what,
            source: Box::new(e),
        }
    }

    /// Wraps an iceoryx2 allocation failure so the message points at `/dev/shm`.
    pub(crate) fn alloc<E>(what: &'static str) -> impl FnOnce(E) -> Self
    where
        E: std::error::Error + Send + Sync + 'static,
    {
        move |e| ShmError::SharedMemoryExhausted {
            what,
            source: Box::new(e),
        }
    }
}

/// Maps a failed loan: only running out of memory points at `/dev/shm`.
pub(crate) fn loan_error(what: &'static str) -> impl FnOnce(LoanError) -> ShmError {
    move |e| match e {
        LoanError::OutOfMemory => ShmError::alloc(what)(e),
        e => ShmError::ipc("loan a shared-memory sample")(e),
    }
}

/// Maps a failed publisher creation: a data segment that cannot be created points at
/// `/dev/shm`, a full service at `max_actors`.
pub(crate) fn publisher_error<'a>(
    what: &'static str,
    run_id: &'a str,
) -> impl FnOnce(PublisherCreateError) -> ShmError + 'a {
    move |e| match e {
        PublisherCreateError::UnableToCreateDataSegment => ShmError::alloc(what)(e),
        PublisherCreateError::ExceedsMaxSupportedPublishers => ShmError::TooManyActors {
            run_id: run_id.to_string(),
        },
        e => ShmError::ipc("create a publisher")(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn allocation_failure_mentions_dev_shm_size() {
        let e = ShmError::alloc("trajectory chunk")(std::io::Error::other("out of memory"));
        let msg = e.to_string();
        assert!(msg.contains("/dev/shm") && msg.contains("shm-size"), "{msg}");
    }
}
