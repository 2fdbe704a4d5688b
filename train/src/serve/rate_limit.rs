//! The registration rate limit: a token bucket, so a fleet may start at once but a client
//! registering in a loop cannot fill the registry's churn.
use std::time::Instant;

/// Registrations per second a learner accepts in the long run.
pub const REGISTER_RATE: f64 = 50.0;
/// Registrations accepted in a burst (a fleet starting at once).
pub const REGISTER_BURST: f64 = 200.0;

/// Classic token bucket: [`REGISTER_RATE`] tokens a second up to [`REGISTER_BURST`], full at
/// the start.
#[derive(Debug)]
pub struct TokenBucket {
    tokens: f64,
    last: Instant,
}

impl Default for TokenBucket {
    fn default() -> Self {
        Self::new()
    }
}

impl TokenBucket {
    /// A full bucket.
    pub fn new() -> Self {
        Self {
            tokens: REGISTER_BURST,
            last: Instant::now(),
        }
    }

    /// Takes a token if one is there (refilled for the time since the last call).
    pub fn take(&mut self) -> bool {
        let now = Instant::now();
        let refill = now.duration_since(self.last).as_secs_f64() * REGISTER_RATE;
        self.tokens = (self.tokens + refill).min(REGISTER_BURST);
        self.last = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}
