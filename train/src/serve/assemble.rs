//! Turning arriving chunks into the rollouts the update consumes.
//!
//! - Synchronous: one rollout per weights version, made of exactly one chunk per env slot of
//!   that version, ordered by env index: the rollout a single process with all envs would have
//!   collected, so the update is the same computation (docs/testing.md; ARCHITECTURE.md, "Sync and async modes").
//! - Asynchronous: chunks of any version within `max_policy_lag`, in arrival order, until the
//!   rollout has the run's env count of streams; a chunk that overshoots is split by env and its
//!   rest starts the next rollout. The behaviour probabilities recorded with each chunk are the
//!   ratio's denominator, so stale data is corrected as PPO corrects its own epochs.
use soap_common::trajectory::Rollout;
use std::collections::BTreeMap;

/// What happened to a chunk offered to a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Offer {
    /// Kept for the next rollout.
    Taken,
    /// Dropped: too old, or a slot already filled for this version.
    Stale,
}

/// Collects one rollout per version from the env slots `0..n_envs`.
#[derive(Debug)]
pub struct SyncBatch {
    n_envs: usize,
    version: u64,
    parts: BTreeMap<usize, Rollout>,
    filled: usize,
}

impl SyncBatch {
    /// Waits for version `version` chunks covering `n_envs` envs.
    pub fn new(n_envs: usize, version: u64) -> Self {
        Self {
            n_envs,
            version,
            parts: BTreeMap::new(),
            filled: 0,
        }
    }

    /// The env slots with no chunk for the current version yet.
    pub fn missing(&self) -> Vec<usize> {
        (0..self.n_envs)
            .filter(|&e| {
                self.parts
                    .range(..=e)
                    .next_back()
                    .is_none_or(|(&f, r)| e >= f + r.shape.n_envs)
            })
            .collect()
    }

    /// Offers the chunk of envs `first_env..` (non-overlapping ranges come from the registry).
    pub fn offer(&mut self, first_env: usize, rollout: Rollout) -> Offer {
        let overlaps = self
            .parts
            .iter()
            .any(|(&f, r)| first_env < f + r.shape.n_envs && f < first_env + rollout.shape.n_envs);
        if rollout.version != self.version || overlaps {
            return Offer::Stale;
        }
        self.filled += rollout.shape.n_envs;
        self.parts.insert(first_env, rollout);
        Offer::Taken
    }

    /// The whole rollout once every env has delivered; then waits for `version + 1`.
    pub fn take(&mut self) -> Option<Rollout> {
        if self.filled < self.n_envs {
            return None;
        }
        let parts: Vec<Rollout> = std::mem::take(&mut self.parts).into_values().collect();
        self.filled = 0;
        self.version += 1;
        Some(Rollout::concat(&parts))
    }
}

/// Collects `n_envs` streams of any recent version.
#[derive(Debug)]
pub struct AsyncBatch {
    n_envs: usize,
    max_policy_lag: u64,
    parts: Vec<Rollout>,
    filled: usize,
}

impl AsyncBatch {
    /// Rollouts of `n_envs` streams; chunks more than `max_policy_lag` versions old are dropped.
    pub fn new(n_envs: usize, max_policy_lag: u64) -> Self {
        Self {
            n_envs,
            max_policy_lag,
            parts: Vec::new(),
            filled: 0,
        }
    }

    /// Offers a chunk while the learner is at version `current`.
    pub fn offer(&mut self, rollout: Rollout, current: u64) -> Offer {
        if current.saturating_sub(rollout.version) > self.max_policy_lag {
            return Offer::Stale;
        }
        self.filled += rollout.shape.n_envs;
        self.parts.push(rollout);
        Offer::Taken
    }

    /// Drops the waiting streams that grew older than `max_policy_lag` while they waited (the
    /// tail of a chunk split by an earlier [`AsyncBatch::take`] is checked again here, not only
    /// at [`AsyncBatch::offer`]); how many parts it dropped.
    pub fn drop_stale(&mut self, current: u64) -> usize {
        let before = self.parts.len();
        let lag = self.max_policy_lag;
        self.parts.retain(|p| current.saturating_sub(p.version) <= lag);
        self.filled = self.parts.iter().map(|p| p.shape.n_envs).sum();
        before - self.parts.len()
    }

    /// A rollout of exactly `n_envs` streams when enough have arrived; its version is the
    /// oldest that contributed. Call [`AsyncBatch::drop_stale`] first, with the current version.
    pub fn take(&mut self) -> Option<Rollout> {
        if self.filled < self.n_envs {
            return None;
        }
        let mut parts = std::mem::take(&mut self.parts);
        let mut need = self.n_envs;
        let mut used = Vec::new();
        while need > 0 {
            let part = parts.remove(0);
            if part.shape.n_envs <= need {
                need -= part.shape.n_envs;
                used.push(part);
            } else {
                let (head, tail) = part.split_envs(need);
                used.push(head);
                parts.insert(0, tail);
                need = 0;
            }
        }
        self.filled = parts.iter().map(|p| p.shape.n_envs).sum();
        self.parts = parts;
        Some(Rollout::concat(&used))
    }

    /// Streams waiting.
    pub fn filled(&self) -> usize {
        self.filled
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use soap_common::trajectory::RolloutShape;

    fn rollout(n_envs: usize, tag: f32, version: u64) -> Rollout {
        let shape = RolloutShape {
            n_envs,
            n_steps: 3,
            n_options: 2,
            obs_dim: 2,
            act_dim: 1,
            state_dim: 0,
            frame_stack: 0,
        };
        let mut r = Rollout::new(shape);
        for (i, x) in r.obs.iter_mut().enumerate() {
            *x = tag + i as f32;
        }
        r.zeta.iter_mut().enumerate().for_each(|(i, z)| *z = tag + i as f32);
        r.version = version;
        r
    }

    #[test]
    fn sync_orders_by_env_and_refuses_stale_or_overlap() {
        let mut batch = SyncBatch::new(3, 4);
        assert_eq!(batch.offer(1, rollout(2, 100.0, 4)), Offer::Taken);
        assert_eq!(batch.offer(1, rollout(2, 100.0, 4)), Offer::Stale);
        assert_eq!(batch.offer(0, rollout(1, 0.0, 3)), Offer::Stale);
        assert!(batch.take().is_none());
        assert_eq!(batch.offer(0, rollout(1, 0.0, 4)), Offer::Taken);
        let whole = batch.take().unwrap();
        assert_eq!(whole, Rollout::concat(&[rollout(1, 0.0, 4), rollout(2, 100.0, 4)]));
        assert_eq!(
            batch.offer(0, rollout(1, 0.0, 4)),
            Offer::Stale,
            "now waiting for version 5"
        );
    }

    #[test]
    fn async_fills_exactly_and_keeps_the_rest() {
        let mut batch = AsyncBatch::new(4, 2);
        assert_eq!(batch.offer(rollout(3, 0.0, 5), 6), Offer::Taken);
        assert_eq!(batch.offer(rollout(3, 50.0, 2), 6), Offer::Stale, "lag 4 > 2");
        assert_eq!(batch.offer(rollout(3, 100.0, 6), 6), Offer::Taken);
        let r = batch.take().unwrap();
        assert_eq!(r.shape.n_envs, 4);
        assert_eq!(r.version, 5);
        assert_eq!(batch.filled(), 2);
        assert!(batch.take().is_none());
    }

    /// The tail of a split chunk ages while it waits: once it is older than the lag allows it
    /// is dropped, not trained on with the next chunk.
    #[test]
    fn async_drops_a_tail_that_aged_past_the_lag() {
        let mut batch = AsyncBatch::new(2, 2);
        assert_eq!(batch.offer(rollout(3, 0.0, 4), 4), Offer::Taken);
        assert_eq!(batch.drop_stale(4), 0);
        assert_eq!(batch.take().unwrap().version, 4);
        assert_eq!(batch.filled(), 1, "one stream of version 4 waits");
        assert_eq!(batch.offer(rollout(1, 10.0, 7), 7), Offer::Taken);
        assert_eq!(batch.drop_stale(7), 1, "lag 3 > 2: the tail goes");
        assert_eq!(batch.filled(), 1);
        assert!(batch.take().is_none());
        assert_eq!(batch.offer(rollout(1, 20.0, 7), 7), Offer::Taken);
        let r = batch.take().unwrap();
        assert_eq!(r.version, 7, "only fresh streams");
    }
}
