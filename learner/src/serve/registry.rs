//! Who is in the run: registered actors, the env slots they hold, and the counters `Status`
//! reports (ARCHITECTURE.md §8.2). One mutex guards it; every critical section is a few field updates.
use soap_proto::{ActorRow, Transport};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// One registered actor.
#[derive(Clone, Debug)]
pub struct ActorEntry {
    /// Human-readable name (hostname-pid).
    pub name: String,
    /// Host it reported.
    pub host: String,
    /// Data plane it uses.
    pub transport: Transport,
    /// Global index of its first env.
    pub first_env: usize,
    /// Envs it steps.
    pub n_envs: usize,
    /// Env steps it has delivered.
    pub steps: u64,
    /// Chunks accepted from it.
    pub chunks: u64,
    /// Chunks rejected from it.
    pub rejected: u64,
    /// Last message of any kind.
    pub last_seen: Instant,
    /// Versions behind, of its last chunk.
    pub policy_lag: u64,
    /// False once it timed out or its stream failed; its env slots are free again.
    pub connected: bool,
}

/// Run-wide counters besides the actors.
#[derive(Clone, Debug, Default)]
pub struct Counters {
    /// Chunks rejected by validation or decoding (both transports).
    pub rejected_chunks: u64,
    /// Chunks dropped for policy lag or as duplicates of a filled sync slot.
    pub stale_chunks: u64,
    /// Calls refused for a missing or wrong token.
    pub unauthenticated: u64,
    /// Actors lost (timeout or broken stream).
    pub lost_actors: u64,
    /// Sum and count of the policy lag of accepted chunks.
    pub lag_sum: u64,
    /// Accepted chunks.
    pub accepted_chunks: u64,
}

/// Registered actors and env slot ownership.
#[derive(Debug)]
pub struct Registry {
    actors: BTreeMap<u64, ActorEntry>,
    next_id: u64,
    /// Sync mode: which actor holds each of the run's envs.
    slots: Vec<Option<u64>>,
    sync: bool,
    /// Counters for `Status`.
    pub counters: Counters,
}

/// Why an actor could not join.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    /// No contiguous free range of env slots of the requested size (sync mode).
    #[error("no {wanted} free env slots: this synchronous run has {total} envs and {free} are free")]
    NoSlots {
        /// Envs requested.
        wanted: usize,
        /// The run's envs.
        total: usize,
        /// Free slots now.
        free: usize,
    },
}

impl Registry {
    /// A registry for a run of `total_envs` env slots (sync) or unbounded envs (async).
    pub fn new(total_envs: usize, sync: bool) -> Self {
        Self {
            actors: BTreeMap::new(),
            next_id: 1,
            slots: vec![None; total_envs],
            sync,
            counters: Counters::default(),
        }
    }

    /// Adds an actor; in sync mode it takes the first free run of `n_envs` slots. In async mode
    /// envs are numbered on from the highest so far (only seeds depend on the index).
    pub fn register(
        &mut self,
        name: String,
        host: String,
        transport: Transport,
        n_envs: usize,
    ) -> Result<(u64, usize), RegisterError> {
        let first_env = if self.sync {
            let free = self.slots.iter().filter(|s| s.is_none()).count();
            let fits = n_envs <= self.slots.len();
            (0..=self.slots.len().saturating_sub(n_envs))
                .filter(|_| fits)
                .find(|&s| self.slots[s..s + n_envs].iter().all(Option::is_none))
                .ok_or(RegisterError::NoSlots {
                    wanted: n_envs,
                    total: self.slots.len(),
                    free,
                })?
        } else {
            self.actors.values().map(|a| a.first_env + a.n_envs).max().unwrap_or(0)
        };
        let id = self.next_id;
        self.next_id += 1;
        if self.sync {
            self.slots[first_env..first_env + n_envs].fill(Some(id));
        }
        let entry = ActorEntry {
            name,
            host,
            transport,
            first_env,
            n_envs,
            steps: 0,
            chunks: 0,
            rejected: 0,
            last_seen: Instant::now(),
            policy_lag: 0,
            connected: true,
        };
        self.actors.insert(id, entry);
        Ok((id, first_env))
    }

    /// A connected actor by id.
    pub fn get_mut(&mut self, id: u64) -> Option<&mut ActorEntry> {
        self.actors.get_mut(&id).filter(|a| a.connected)
    }

    /// Marks an actor alive now.
    pub fn touch(&mut self, id: u64) -> bool {
        match self.get_mut(id) {
            Some(a) => {
                a.last_seen = Instant::now();
                true
            }
            None => false,
        }
    }

    /// Marks `id` lost and frees its slots (its unfinished chunk never arrived, so nothing of it
    /// is half-used).
    pub fn lose(&mut self, id: u64) {
        if let Some(a) = self.actors.get_mut(&id).filter(|a| a.connected) {
            a.connected = false;
            self.counters.lost_actors += 1;
            for slot in self.slots.iter_mut().filter(|s| **s == Some(id)) {
                *slot = None;
            }
        }
    }

    /// Loses every actor silent for longer than `timeout`; returns how many.
    pub fn expire(&mut self, timeout: Duration) -> usize {
        let now = Instant::now();
        let stale: Vec<u64> = self
            .actors
            .iter()
            .filter(|(_, a)| a.connected && now.duration_since(a.last_seen) > timeout)
            .map(|(&id, _)| id)
            .collect();
        for &id in &stale {
            self.lose(id);
        }
        stale.len()
    }

    /// Async chunk budget per actor and version: `slack` × the chunks each must send for the
    /// connected actors together to deliver the run's `n_envs` streams once (at least 1, so a
    /// lone actor never starves). Slack above 1 lets fast actors cover for slow ones, at the
    /// price of chunks that go stale.
    pub fn chunk_budget(&self, n_envs: usize, slack: f64) -> u32 {
        let connected: usize = self.actors.values().filter(|a| a.connected).map(|a| a.n_envs).sum();
        let fair = n_envs.div_ceil(connected.max(1)) as f64;
        (fair * slack).ceil().max(1.0) as u32
    }

    /// One `Status` row per actor ever registered (lost ones with `connected = false`).
    pub fn rows(&self) -> Vec<ActorRow> {
        let now = Instant::now();
        self.actors
            .iter()
            .map(|(&id, a)| ActorRow {
                id,
                name: a.name.clone(),
                host: a.host.clone(),
                transport: a.transport as i32,
                envs: a.n_envs as u32,
                first_env: a.first_env as u32,
                steps: a.steps,
                last_seen_s: now.duration_since(a.last_seen).as_secs_f64(),
                policy_lag: a.policy_lag,
                connected: a.connected,
                chunks: a.chunks,
                rejected: a.rejected,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sync_slots_are_exclusive_and_freed_on_loss() {
        let mut r = Registry::new(4, true);
        let (a, fa) = r.register("a".into(), "h".into(), Transport::Grpc, 2).unwrap();
        let (_, fb) = r.register("b".into(), "h".into(), Transport::Shm, 2).unwrap();
        assert_eq!((fa, fb), (0, 2));
        assert!(matches!(
            r.register("c".into(), "h".into(), Transport::Grpc, 1),
            Err(RegisterError::NoSlots { free: 0, .. })
        ));
        r.lose(a);
        assert_eq!(r.counters.lost_actors, 1);
        assert!(r.get_mut(a).is_none());
        let (_, fc) = r.register("c".into(), "h".into(), Transport::Grpc, 2).unwrap();
        assert_eq!(fc, 0);
        assert!(r.register("d".into(), "h".into(), Transport::Grpc, 5).is_err());
    }

    #[test]
    fn async_budget_covers_one_update_and_follows_the_actors() {
        let mut r = Registry::new(16, false);
        assert_eq!(r.chunk_budget(16, 1.0), 16, "no actor yet: any one may fill the update");
        let (a, _) = r.register("a".into(), "h".into(), Transport::Grpc, 8).unwrap();
        assert_eq!(r.chunk_budget(16, 1.0), 2);
        r.register("b".into(), "h".into(), Transport::Grpc, 8).unwrap();
        assert_eq!(r.chunk_budget(16, 1.0), 1);
        assert_eq!(r.chunk_budget(16, 1.5), 2);
        r.lose(a);
        assert_eq!(r.chunk_budget(16, 1.0), 2, "the survivor covers the lost share");
    }

    #[test]
    fn async_envs_number_on() {
        let mut r = Registry::new(2, false);
        let (_, f1) = r.register("a".into(), "h".into(), Transport::Grpc, 3).unwrap();
        let (_, f2) = r.register("b".into(), "h".into(), Transport::Grpc, 3).unwrap();
        assert_eq!((f1, f2), (0, 3));
    }
}
