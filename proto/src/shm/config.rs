//! What the learner and its actors agree on for one run's shared-memory services.
//!
//! Both sides build the services from the same [`ShmConfig`]; iceoryx2 refuses to open a
//! service whose quality-of-service settings differ from the creator's, so the limits live
//! here once and the private `services` module turns them into builders for both sides.

use std::time::Duration;

use super::error::ShmError;

/// Chunks each actor may have queued at the learner before its `send_chunk` waits: enough
/// to keep an actor stepping while the learner copies out the previous chunks.
pub const CHUNKS_IN_FLIGHT_PER_ACTOR: usize = 4;

/// Ports and nodes beyond `max_actors`: a restarted actor registers before the learner's
/// periodic dead-node cleanup has removed the ports of its killed predecessor.
pub const SPARE_PORTS: usize = 4;

/// The limits of one run's shared-memory data plane.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ShmConfig {
    /// The run id; the services are `soap/<run_id>/{traj,weights,wake}`. Letters, digits,
    /// `-`, `_` and `.` only, so it is a valid iceoryx2 service name and file name.
    pub run_id: String,
    /// Most actors that may be connected at once over shared memory.
    pub max_actors: usize,
    /// Largest trajectory chunk in bytes; larger ones are refused on send.
    pub max_chunk_bytes: usize,
    /// Largest weights payload in bytes; larger ones are refused on publish.
    pub max_weights_bytes: usize,
    /// How long an actor's `send_chunk` waits for room in the learner's buffer before it
    /// gives up with [`ShmError::DeliveryTimeout`]: a `kill -9`'d learner never drains it.
    /// Long enough to cover a learner busy with an update.
    pub send_timeout: Duration,
    /// How long `ShmActor::open` waits for the learner's subscriber to appear (the learner
    /// creates the services a moment before it subscribes).
    pub connect_timeout: Duration,
}

impl ShmConfig {
    /// A config with the default limits: 16 actors, 16 MiB chunks, 64 MiB weights,
    /// 30 s send timeout, 2 s connect timeout.
    pub fn new(run_id: impl Into<String>) -> Self {
        Self {
            run_id: run_id.into(),
            max_actors: 16,
            max_chunk_bytes: 16 << 20,
            max_weights_bytes: 64 << 20,
            send_timeout: Duration::from_secs(30),
            connect_timeout: Duration::from_secs(2),
        }
    }

    /// The config a learner and its actors both derive from the run's announcement (run id and
    /// chunk limit): iceoryx2 opens a service only with the settings it was created with.
    pub fn for_run(run_id: impl Into<String>, max_chunk_bytes: usize) -> Self {
        Self {
            max_chunk_bytes,
            ..Self::new(run_id)
        }
    }

    /// `soap/<run_id>`: what the learner tells actors at registration.
    pub fn service_prefix(&self) -> String {
        format!("soap/{}", self.run_id)
    }

    /// Rejects configs that cannot name or size the services.
    pub fn validate(&self) -> Result<(), ShmError> {
        let bad = |msg: String| Err(ShmError::InvalidConfig(msg));
        if self.run_id.is_empty() || self.run_id.len() > 64 {
            return bad(format!(
                "run id must have 1 to 64 characters, got {}",
                self.run_id.len()
            ));
        }
        if let Some(c) = self
            .run_id
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
        {
            return bad(format!(
                "run id `{}` contains `{c}`: use letters, digits, `-`, `_` or `.`",
                self.run_id
            ));
        }
        if self.max_actors == 0 {
            return bad("max_actors must be at least 1".into());
        }
        if self.max_chunk_bytes == 0 || self.max_weights_bytes == 0 {
            return bad("max_chunk_bytes and max_weights_bytes must be at least 1".into());
        }
        Ok(())
    }

    /// Publisher, subscriber and node limit for the services: `max_actors` plus spares.
    pub(crate) fn port_limit(&self) -> usize {
        self.max_actors + SPARE_PORTS
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn validate_rejects_unnameable_and_empty_limits() {
        assert!(ShmConfig::new("run-1.a_b").validate().is_ok());
        for bad in ["", "a/b", "a b", &"x".repeat(65)] {
            assert!(ShmConfig::new(bad).validate().is_err(), "{bad:?}");
        }
        let mut cfg = ShmConfig::new("r");
        cfg.max_actors = 0;
        assert!(cfg.validate().is_err());
        let mut cfg = ShmConfig::new("r");
        cfg.max_chunk_bytes = 0;
        assert!(cfg.validate().is_err());
    }
}
