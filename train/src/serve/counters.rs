//! The run-wide counters `Status` reports: counts that only grow, kept as atomics beside the
//! registry rather than inside its lock, so a refusal at the token gate, a drop on the shm
//! bridge or a stale chunk in the trainer counts without waiting for the registry.
use std::sync::atomic::{AtomicU64, Ordering};

/// A count that only grows, shared between threads without a lock.
#[derive(Debug, Default)]
pub struct Counter(AtomicU64);

impl Counter {
    /// Adds `n` to the count.
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }

    /// Adds one to the count.
    pub fn incr(&self) {
        self.add(1);
    }

    /// The count now.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// Run-wide counters besides the actors' own.
#[derive(Debug, Default)]
pub struct Counters {
    /// Chunks rejected by validation or decoding (both transports).
    pub rejected_chunks: Counter,
    /// Chunks dropped for policy lag, as duplicates of a filled sync slot, or for a slice
    /// their sender no longer holds.
    pub stale_chunks: Counter,
    /// Calls refused for a missing or wrong token or actor secret.
    pub unauthenticated: Counter,
    /// Actors lost (timeout or broken stream).
    pub lost_actors: Counter,
    /// Sum of the policy lag of accepted chunks (over `accepted_chunks`: the mean lag).
    pub lag_sum: Counter,
    /// Accepted chunks.
    pub accepted_chunks: Counter,
}

/// One actor's chunk figures for its `Status` row, shared with the chunks it has in flight:
/// a chunk identified under the registry lock is counted here after decoding, without it.
#[derive(Debug)]
pub struct ActorTally {
    /// Env steps it has delivered.
    pub steps: Counter,
    /// Chunks accepted from it.
    pub chunks: Counter,
    /// Chunks rejected from it.
    pub rejected: Counter,
    /// Versions behind, of its last accepted chunk.
    policy_lag: AtomicU64,
    /// Cleared when the actor is lost: a chunk decoded after that no longer counts in its row.
    connected: std::sync::atomic::AtomicBool,
}

impl Default for ActorTally {
    fn default() -> Self {
        Self {
            steps: Counter::default(),
            chunks: Counter::default(),
            rejected: Counter::default(),
            policy_lag: AtomicU64::new(0),
            connected: std::sync::atomic::AtomicBool::new(true),
        }
    }
}

impl ActorTally {
    /// Versions behind, of its last accepted chunk.
    pub fn policy_lag(&self) -> u64 {
        self.policy_lag.load(Ordering::Relaxed)
    }

    /// Whether the actor is still connected (its row still takes its chunks' counts).
    pub fn connected(&self) -> bool {
        self.connected.load(Ordering::Relaxed)
    }

    /// Counts an accepted chunk of `steps` env steps, `lag` versions behind.
    pub fn accept(&self, steps: u64, lag: u64) {
        self.chunks.incr();
        self.steps.add(steps);
        self.policy_lag.store(lag, Ordering::Relaxed);
    }

    /// Marks the actor lost (the registry does, under its lock).
    pub(crate) fn disconnect(&self) {
        self.connected.store(false, Ordering::Relaxed);
    }
}
