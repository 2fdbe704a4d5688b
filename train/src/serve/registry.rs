//! Who is in the run: registered actors, their secrets and `seq`, and the env slices they step.
//! One mutex guards it; every critical section is a few field updates. The counters `Status`
//! reports are atomics beside it ([`super::counters`]), and so is each actor's chunk tally, so
//! a chunk's admission takes the lock once, to identify its sender.
//!
//! Bounded by construction, so hostile or buggy clients cannot grow it: at most
//! [`MAX_CONNECTED`] connected actors and [`KEEP_LOST`] lost ones, names and hosts of at most
//! [`MAX_LABEL_CHARS`] printable characters, registrations rate-limited by a token bucket
//! ([`super::rate_limit`]), and
//! async env indices reused once their actor is gone (so `first_env` never exceeds the envs of
//! the connected actors).
//!
//! Sync mode keeps every env slot of the run stepped by someone: a lost actor's slices are
//! adopted by the connected actor with the fewest envs (it steps fresh envs for them, seeded
//! from the run seed and the global env index), and a newcomer takes adopted slots back.
use super::counters::{ActorTally, Counters};
use super::rate_limit::TokenBucket;
use soap_proto::{ActorRow, EnvSlice, Transport};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

mod slots;
pub use slots::Slice;

/// Most actors connected at once; more registrations are refused (RESOURCE_EXHAUSTED).
pub const MAX_CONNECTED: usize = 1024;
/// Longest reason an actor's leaving heartbeat may leave in `Status`.
pub const MAX_REASON_CHARS: usize = 1000;
/// Lost actors kept for `Status` (the most recently lost); older ones are forgotten.
pub const KEEP_LOST: usize = 64;
/// Longest actor name or host, in characters.
pub const MAX_LABEL_CHARS: usize = 64;
/// Bytes of an actor's secret (128 bits).
pub const SECRET_BYTES: usize = 16;

/// One registered actor.
#[derive(Clone, Debug)]
pub struct ActorEntry {
    /// Human-readable name (hostname-pid), printable and bounded.
    pub name: String,
    /// Host it reported, printable and bounded.
    pub host: String,
    /// Data plane it registered; chunks over the other one are refused.
    pub transport: Transport,
    /// Global index of its own first env.
    pub first_env: usize,
    /// Envs of its own slice.
    pub n_envs: usize,
    /// Sync mode: slices of lost actors it steps besides its own.
    pub adopted: Vec<Slice>,
    /// Sync mode: adopted slices taken back lately (chunks for them are stale, not bad).
    released: Vec<Slice>,
    /// What its chunks and heartbeats must carry.
    secret: [u8; SECRET_BYTES],
    /// Smallest `seq` its next chunk may have (replays and reordering are refused).
    next_seq: u64,
    /// Its chunks' figures (steps, accepted, rejected, lag), counted outside the lock.
    pub tally: Arc<ActorTally>,
    /// Last message of any kind.
    pub last_seen: Instant,
    /// False once it timed out or its stream failed; its env slots are free again.
    pub connected: bool,
    /// When it was lost (for pruning the oldest lost rows).
    lost_at: Option<Instant>,
    /// Why it left, when it said so before going (its env raised, ...).
    pub left_reason: Option<String>,
    /// When it last got slots to fill (registered, or adopted a lost actor's).
    slots_since: Instant,
}

impl ActorEntry {
    /// Its own slice, then the adopted ones.
    pub fn slices(&self) -> Vec<Slice> {
        let own = Slice {
            first: self.first_env,
            n: self.n_envs,
        };
        std::iter::once(own).chain(self.adopted.iter().copied()).collect()
    }

    fn held_envs(&self) -> usize {
        self.n_envs + self.adopted.iter().map(|s| s.n).sum::<usize>()
    }
}

/// Registered actors and env slot ownership.
#[derive(Debug)]
pub struct Registry {
    actors: BTreeMap<u64, ActorEntry>,
    next_id: u64,
    /// Sync mode: which actor steps each of the run's envs now.
    slots: Vec<Option<u64>>,
    total_envs: usize,
    sync: bool,
    bucket: TokenBucket,
    /// The run's counters (shared with the rest of the server, outside the lock).
    counters: Arc<Counters>,
}

/// Why an actor could not join.
#[derive(Debug, thiserror::Error)]
pub enum RegisterError {
    /// No contiguous free range of env slots of the requested size now (sync mode); one may
    /// free up, so the actor retries.
    #[error("no {wanted} free env slots now: this synchronous run has {total} envs and {free} are free")]
    NoSlots {
        /// Envs requested.
        wanted: usize,
        /// The run's envs.
        total: usize,
        /// Free slots now.
        free: usize,
    },
    /// More envs than the run has at all: retrying cannot help.
    #[error("{wanted} envs asked for, but this run has only {total}: pass --envs {total} or fewer (or omit --envs)")]
    TooMany {
        /// Envs requested.
        wanted: usize,
        /// The run's envs.
        total: usize,
    },
    /// [`MAX_CONNECTED`] actors are connected.
    #[error("{MAX_CONNECTED} actors are connected already")]
    Full,
    /// Registrations come faster than [`super::rate_limit::REGISTER_RATE`] per second.
    #[error("too many registrations, retry in a moment")]
    RateLimited,
}

/// Why a chunk or heartbeat is not accepted as coming from the actor it names.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum IdentityError {
    /// No connected actor has this id.
    #[error("actor {0} is not registered (lost after a timeout?): register again")]
    Unknown(u64),
    /// The secret does not match the actor's.
    #[error("wrong secret for actor {0}")]
    Forged(u64),
    /// The actor registered the other transport.
    #[error("actor {0} registered {1}, this came over {2}")]
    WrongTransport(u64, &'static str, &'static str),
    /// `seq` is not above the last one accepted.
    #[error("chunk seq {seq} of actor {id} replayed or out of order (next is at least {next})")]
    Replayed {
        /// The actor.
        id: u64,
        /// What the chunk said.
        seq: u64,
        /// The least acceptable.
        next: u64,
    },
    /// The chunk is for a slice the actor no longer steps (adopted slots taken back).
    #[error("actor {0} no longer holds envs {1}..{2}")]
    StaleSlice(u64, usize, usize),
    /// `seq` is the largest u64: the next one could not be above it, so replay protection would
    /// end (an actor counts from 0 and never gets near it).
    #[error("chunk seq {1} of actor {0} is the largest sequence number: refused")]
    SeqExhausted(u64, u64),
}

fn transport_name(t: Transport) -> &'static str {
    match t {
        Transport::Shm => "shm",
        Transport::Grpc => "grpc",
        Transport::Unspecified => "unspecified",
    }
}

/// A name or host as the registry keeps it: control characters (terminal escapes, newlines)
/// removed. `None` when longer than [`MAX_LABEL_CHARS`].
pub fn clean_label(s: &str) -> Option<String> {
    (s.chars().count() <= MAX_LABEL_CHARS).then(|| s.chars().filter(|c| !c.is_control()).collect())
}

/// Compares without an early exit, so response time does not reveal a matching prefix.
pub fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// A fresh secret from the operating system's RNG.
fn new_secret() -> [u8; SECRET_BYTES] {
    use rand::TryRngCore;
    let mut s = [0u8; SECRET_BYTES];
    rand::rngs::OsRng
        .try_fill_bytes(&mut s)
        .expect("the operating system's random number generator failed");
    s
}

/// What a successful registration hands the actor.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Registered {
    /// Its id.
    pub id: u64,
    /// Its own slice's first env.
    pub first_env: usize,
    /// Envs granted.
    pub n_envs: usize,
    /// What its chunks and heartbeats must carry.
    pub secret: [u8; SECRET_BYTES],
}

impl Registry {
    /// A registry for a run of `total_envs` env slots (sync) or of `total_envs` envs per update
    /// (async), counting refusals and lost actors in `counters`.
    pub fn new(total_envs: usize, sync: bool, counters: Arc<Counters>) -> Self {
        Self {
            actors: BTreeMap::new(),
            next_id: 1,
            slots: vec![None; if sync { total_envs } else { 0 }],
            total_envs,
            sync,
            bucket: TokenBucket::new(),
            counters,
        }
    }

    /// Adds an actor asking for `n_envs` envs (0: what the run offers: in sync mode every slot
    /// of the first free range, in async mode the run's env count). Sync mode takes free slots
    /// or slots another actor only adopted; async mode takes the lowest free env indices.
    /// `name` and `host` must have passed [`clean_label`].
    pub fn register(
        &mut self,
        name: String,
        host: String,
        transport: Transport,
        n_envs: usize,
    ) -> Result<Registered, RegisterError> {
        // Either mode: an actor stepping more envs than the run trains on would fill every
        // rollout alone with envs no other actor could take over.
        if n_envs > self.total_envs {
            return Err(RegisterError::TooMany {
                wanted: n_envs,
                total: self.total_envs,
            });
        }
        if self.actors.values().filter(|a| a.connected).count() >= MAX_CONNECTED {
            return Err(RegisterError::Full);
        }
        if !self.bucket.take() {
            return Err(RegisterError::RateLimited);
        }
        let slice = if self.sync {
            self.free_sync_range(n_envs)?
        } else {
            let n = if n_envs == 0 { self.total_envs.max(1) } else { n_envs };
            Slice {
                first: self.free_async_start(n),
                n,
            }
        };
        let id = self.next_id;
        self.next_id += 1;
        if self.sync {
            self.take_back(slice);
            self.slots[slice.first..slice.end()].fill(Some(id));
        }
        let secret = new_secret();
        let entry = ActorEntry {
            name,
            host,
            transport,
            first_env: slice.first,
            n_envs: slice.n,
            adopted: Vec::new(),
            released: Vec::new(),
            secret,
            next_seq: 0,
            tally: Arc::new(ActorTally::default()),
            last_seen: Instant::now(),
            slots_since: Instant::now(),
            connected: true,
            lost_at: None,
            left_reason: None,
        };
        self.actors.insert(id, entry);
        Ok(Registered {
            id,
            first_env: slice.first,
            n_envs: slice.n,
            secret,
        })
    }

    /// A connected actor by id.
    pub fn get_mut(&mut self, id: u64) -> Option<&mut ActorEntry> {
        self.actors.get_mut(&id).filter(|a| a.connected)
    }

    /// The connected actor `id` if `secret` is its own and `via` the transport it registered
    /// (`None`: any, for control-plane calls); marks it alive.
    pub fn authenticate(
        &mut self,
        id: u64,
        secret: &[u8],
        via: Option<Transport>,
    ) -> Result<&mut ActorEntry, IdentityError> {
        let Some(a) = self.actors.get_mut(&id).filter(|a| a.connected) else {
            return Err(IdentityError::Unknown(id));
        };
        if !constant_time_eq(secret, &a.secret) {
            return Err(IdentityError::Forged(id));
        }
        if let Some(via) = via.filter(|&t| t != a.transport) {
            return Err(IdentityError::WrongTransport(
                id,
                transport_name(a.transport),
                transport_name(via),
            ));
        }
        a.last_seen = Instant::now();
        Ok(a)
    }

    /// Identity, transport, sequence and slice checks of a chunk from actor `id`; the slice it
    /// covers and its sender's tally (where the caller counts the chunk once decoded, after
    /// the lock). Counts every refusal. A stale slice is not the sender's fault (its slices
    /// changed while the chunk was under way): the caller drops it without ending the stream.
    pub fn check_chunk(
        &mut self,
        id: u64,
        secret: &[u8],
        seq: u64,
        via: Transport,
        first_env: usize,
        n_envs: usize,
    ) -> Result<(Slice, Arc<ActorTally>), IdentityError> {
        let checked = self.authenticate(id, secret, Some(via)).and_then(|a| {
            if seq < a.next_seq {
                a.tally.rejected.incr();
                return Err(IdentityError::Replayed {
                    id,
                    seq,
                    next: a.next_seq,
                });
            }
            let Some(next) = seq.checked_add(1) else {
                a.tally.rejected.incr();
                return Err(IdentityError::SeqExhausted(id, seq));
            };
            a.next_seq = next;
            let wanted = Slice {
                first: first_env,
                n: n_envs,
            };
            let slices = a.slices();
            if slices.contains(&wanted) {
                return Ok((wanted, Arc::clone(&a.tally)));
            }
            if a.released.contains(&wanted) {
                return Err(IdentityError::StaleSlice(id, first_env, first_env + n_envs));
            }
            // Never its slice: validation against its own names the mismatch precisely.
            Ok((slices[0], Arc::clone(&a.tally)))
        });
        match &checked {
            Err(IdentityError::Forged(_)) => self.counters.unauthenticated.incr(),
            Err(IdentityError::StaleSlice(..)) => self.counters.stale_chunks.incr(),
            Err(_) => self.counters.rejected_chunks.incr(),
            Ok(_) => {}
        }
        checked
    }

    /// A heartbeat from `id`: its current slices (sync) if the secret is right.
    pub fn heartbeat(&mut self, id: u64, secret: &[u8]) -> Result<Vec<Slice>, IdentityError> {
        let result = self.authenticate(id, secret, None).map(|a| a.slices());
        if matches!(result, Err(IdentityError::Forged(_))) {
            self.counters.unauthenticated.incr();
        }
        result
    }

    /// An actor that stops for good and says why (its last heartbeat): lost at once, with the
    /// reason (control characters removed, at most [`MAX_REASON_CHARS`]) kept for `Status`.
    pub fn leave(&mut self, id: u64, secret: &[u8], reason: &str) -> Result<(), IdentityError> {
        let entry = self.authenticate(id, secret, None)?;
        entry.left_reason = Some(
            reason
                .chars()
                .filter(|c| !c.is_control())
                .take(MAX_REASON_CHARS)
                .collect(),
        );
        self.lose(id);
        Ok(())
    }

    /// Marks `id` lost. Sync mode hands its slices to the connected actor stepping the fewest
    /// envs (freed if nobody is left); its unfinished chunk never arrived, so nothing of it is
    /// half-used.
    pub fn lose(&mut self, id: u64) {
        let Some(a) = self.actors.get_mut(&id).filter(|a| a.connected) else {
            return;
        };
        a.connected = false;
        a.tally.disconnect();
        a.lost_at = Some(Instant::now());
        let orphans = a.slices();
        a.adopted.clear();
        self.counters.lost_actors.incr();
        if self.sync {
            for s in orphans {
                let adopter = self
                    .actors
                    .iter()
                    .filter(|(_, a)| a.connected)
                    .min_by_key(|(&aid, a)| (a.held_envs(), aid))
                    .map(|(&aid, _)| aid);
                self.slots[s.first..s.end()].fill(adopter);
                if let Some(a) = adopter.and_then(|aid| self.actors.get_mut(&aid)) {
                    a.adopted.push(s);
                    a.slots_since = Instant::now();
                }
            }
        }
        self.prune();
    }

    /// Forgets the oldest lost actors beyond [`KEEP_LOST`].
    fn prune(&mut self) {
        let mut lost: Vec<(Instant, u64)> = self
            .actors
            .iter()
            .filter_map(|(&id, a)| a.lost_at.map(|t| (t, id)))
            .collect();
        if lost.len() <= KEEP_LOST {
            return;
        }
        lost.sort_unstable();
        for (_, id) in &lost[..lost.len() - KEEP_LOST] {
            self.actors.remove(id);
        }
    }

    /// Sync mode: loses every connected actor that holds one of the env slots in `missing`
    /// (no chunk for the current version yet) and got its slots, like the version itself
    /// (`published`), more than `deadline` ago: an actor that heartbeats but sends nothing (a
    /// hung env) must not hold the run. Its slots go to the others; returns how many were lost.
    pub fn expire_chunkless(&mut self, missing: &[usize], published: Instant, deadline: Duration) -> usize {
        if !self.sync {
            return 0;
        }
        let now = Instant::now();
        let mut holders: Vec<u64> = missing
            .iter()
            .filter_map(|&e| self.slots.get(e).copied().flatten())
            .collect();
        holders.sort_unstable();
        holders.dedup();
        let late: Vec<u64> = holders
            .into_iter()
            .filter(|id| {
                self.actors
                    .get(id)
                    .is_some_and(|a| a.connected && now.duration_since(a.slots_since.max(published)) > deadline)
            })
            .collect();
        for &id in &late {
            if let Some(a) = self.actors.get_mut(&id) {
                a.left_reason = Some(format!(
                    "sent no chunk for {:.0} s while holding env slots (--chunk-timeout)",
                    deadline.as_secs_f64()
                ));
            }
            self.lose(id);
        }
        late.len()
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

    /// One `Status` row per connected actor and per recently lost one (`connected = false`).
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
                steps: a.tally.steps.get(),
                last_seen_s: now.duration_since(a.last_seen).as_secs_f64(),
                policy_lag: a.tally.policy_lag(),
                connected: a.connected,
                chunks: a.tally.chunks.get(),
                rejected: a.tally.rejected.get(),
                slices: if a.connected {
                    a.slices().into_iter().map(EnvSlice::from).collect()
                } else {
                    Vec::new()
                },
                left_reason: a.left_reason.clone().unwrap_or_default(),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::serve::rate_limit::REGISTER_BURST;

    fn registry(total_envs: usize, sync: bool) -> Registry {
        Registry::new(total_envs, sync, Arc::default())
    }

    fn reg(r: &mut Registry, n: usize) -> Result<Registered, RegisterError> {
        r.register("a".into(), "h".into(), Transport::Grpc, n)
    }

    #[test]
    fn sync_slots_are_exclusive_and_a_lost_actors_slice_is_adopted_then_taken_back() {
        let mut r = registry(4, true);
        let a = reg(&mut r, 2).unwrap();
        let b = reg(&mut r, 2).unwrap();
        assert_eq!((a.first_env, b.first_env), (0, 2));
        assert!(matches!(reg(&mut r, 1), Err(RegisterError::NoSlots { free: 0, .. })));
        assert!(matches!(reg(&mut r, 5), Err(RegisterError::TooMany { total: 4, .. })));
        r.lose(a.id);
        assert_eq!(r.counters.lost_actors.get(), 1);
        assert!(r.get_mut(a.id).is_none());
        let held = r.heartbeat(b.id, &b.secret).unwrap();
        assert_eq!(
            held,
            vec![Slice { first: 2, n: 2 }, Slice { first: 0, n: 2 }],
            "b adopts a's envs"
        );
        let c = reg(&mut r, 0).unwrap();
        assert_eq!(
            (c.first_env, c.n_envs),
            (0, 2),
            "a newcomer takes the adopted envs back"
        );
        assert_eq!(r.heartbeat(b.id, &b.secret).unwrap(), vec![Slice { first: 2, n: 2 }]);
    }

    #[test]
    fn a_partial_take_back_splits_the_adopted_slice() {
        let mut r = registry(4, true);
        let a = reg(&mut r, 3).unwrap();
        let b = reg(&mut r, 1).unwrap();
        r.lose(a.id);
        let c = reg(&mut r, 1).unwrap();
        assert_eq!(c.first_env, 0);
        assert_eq!(
            r.heartbeat(b.id, &b.secret).unwrap(),
            vec![Slice { first: 3, n: 1 }, Slice { first: 1, n: 2 }]
        );
    }

    #[test]
    fn chunks_need_the_secret_the_transport_and_a_fresh_seq() {
        let mut r = registry(2, false);
        let a = reg(&mut r, 2).unwrap();
        let b = reg(&mut r, 2).unwrap();
        assert_ne!(a.secret, b.secret);
        assert_eq!(
            r.check_chunk(a.id, &b.secret, 0, Transport::Grpc, 0, 2).err(),
            Some(IdentityError::Forged(a.id))
        );
        assert_eq!(r.counters.unauthenticated.get(), 1);
        assert!(matches!(
            r.check_chunk(a.id, &a.secret, 0, Transport::Shm, 0, 2),
            Err(IdentityError::WrongTransport(..))
        ));
        assert!(r.check_chunk(a.id, &a.secret, 0, Transport::Grpc, 0, 2).is_ok());
        assert!(r.check_chunk(a.id, &a.secret, 3, Transport::Grpc, 0, 2).is_ok());
        assert!(matches!(
            r.check_chunk(a.id, &a.secret, 3, Transport::Grpc, 0, 2),
            Err(IdentityError::Replayed { next: 4, .. })
        ));
        assert!(matches!(
            r.check_chunk(a.id, &a.secret, 1, Transport::Grpc, 0, 2),
            Err(IdentityError::Replayed { .. })
        ));
        assert_eq!(r.heartbeat(b.id, &a.secret), Err(IdentityError::Forged(b.id)));
        // The largest seq would wrap the next one to 0 and switch replay protection off.
        assert_eq!(
            r.check_chunk(b.id, &b.secret, u64::MAX, Transport::Grpc, 2, 2).err(),
            Some(IdentityError::SeqExhausted(b.id, u64::MAX))
        );
        assert!(r.check_chunk(b.id, &b.secret, 0, Transport::Grpc, 2, 2).is_ok());
        assert!(matches!(
            r.check_chunk(b.id, &b.secret, 0, Transport::Grpc, 2, 2),
            Err(IdentityError::Replayed { next: 1, .. })
        ));
    }

    /// A sync actor that heartbeats but sends no chunk loses its slots once the deadline has
    /// passed since both the version and its own slots; the adopter gets a fresh deadline.
    #[test]
    fn a_sync_actor_without_chunks_loses_its_slots_after_the_deadline() {
        let mut r = registry(4, true);
        let a = reg(&mut r, 2).unwrap();
        let b = reg(&mut r, 2).unwrap();
        let deadline = Duration::from_millis(50);
        let published = Instant::now();
        assert_eq!(
            r.expire_chunkless(&[2, 3], published, deadline),
            0,
            "within the deadline"
        );
        std::thread::sleep(Duration::from_millis(80));
        assert_eq!(r.expire_chunkless(&[], published, deadline), 0, "every slot delivered");
        assert_eq!(r.expire_chunkless(&[2, 3], published, deadline), 1);
        assert!(!r.actors[&b.id].connected);
        assert!(r.actors[&b.id]
            .left_reason
            .as_deref()
            .unwrap()
            .contains("--chunk-timeout"));
        let held = r.heartbeat(a.id, &a.secret).unwrap();
        assert_eq!(held.len(), 2, "a adopted b's slots: {held:?}");
        // a just got them: not expired for b's lateness, even with the old version time.
        assert_eq!(r.expire_chunkless(&[2, 3], published, deadline), 0);
        let mut asynchronous = registry(4, false);
        reg(&mut asynchronous, 2).unwrap();
        std::thread::sleep(Duration::from_millis(80));
        assert_eq!(
            asynchronous.expire_chunkless(&[0, 1], published, deadline),
            0,
            "sync only"
        );
    }

    #[test]
    fn async_envs_reuse_freed_ranges() {
        let mut r = registry(3, false);
        let a = reg(&mut r, 3).unwrap();
        let b = reg(&mut r, 3).unwrap();
        assert_eq!((a.first_env, b.first_env), (0, 3));
        assert_eq!(reg(&mut r, 0).unwrap().n_envs, 3, "0 asks for the run's env count");
        // More envs than the run trains on are refused in async mode too.
        assert!(matches!(reg(&mut r, 4), Err(RegisterError::TooMany { total: 3, .. })));
        for _ in 0..100 {
            r.lose(a.id);
            let again = reg(&mut r, 3).unwrap();
            assert_eq!(again.first_env, 0, "the freed range is reused");
            r.lose(again.id);
            r.bucket = TokenBucket::new();
        }
    }

    #[test]
    fn lost_rows_are_pruned_connected_actors_capped_and_registration_rate_limited() {
        let mut r = registry(1, false);
        for _ in 0..(KEEP_LOST + 10) {
            let a = reg(&mut r, 1).unwrap();
            r.lose(a.id);
        }
        assert_eq!(r.rows().len(), KEEP_LOST);
        let mut refused = 0;
        for _ in 0..REGISTER_BURST as usize {
            refused += reg(&mut r, 1).is_err() as usize;
        }
        assert!(
            matches!(reg(&mut r, 1), Err(RegisterError::RateLimited)),
            "the burst is spent"
        );
        assert!(refused > 0, "the burst minus the {} lost ones ran out", KEEP_LOST + 10);
        r.bucket = TokenBucket::new();
        while r.actors.values().filter(|a| a.connected).count() < MAX_CONNECTED {
            r.bucket = TokenBucket::new();
            reg(&mut r, 1).unwrap();
        }
        assert!(matches!(reg(&mut r, 1), Err(RegisterError::Full)));
    }

    #[test]
    fn labels_are_bounded_and_stripped_of_control_characters() {
        assert_eq!(clean_label("ok\x1b[2Jname\n").as_deref(), Some("ok[2Jname"));
        assert!(clean_label(&"x".repeat(MAX_LABEL_CHARS + 1)).is_none());
        assert!(clean_label(&"é".repeat(MAX_LABEL_CHARS)).is_some());
    }

    #[test]
    fn async_budget_covers_one_update_and_follows_the_actors() {
        let mut r = registry(16, false);
        assert_eq!(r.chunk_budget(16, 1.0), 16, "no actor yet: any one may fill the update");
        let a = reg(&mut r, 8).unwrap();
        assert_eq!(r.chunk_budget(16, 1.0), 2);
        reg(&mut r, 8).unwrap();
        assert_eq!(r.chunk_budget(16, 1.0), 1);
        assert_eq!(r.chunk_budget(16, 1.5), 2);
        r.lose(a.id);
        assert_eq!(r.chunk_budget(16, 1.0), 2, "the survivor covers the lost share");
    }

    #[test]
    fn a_leaving_actor_is_lost_at_once_with_its_reason() {
        let mut r = registry(4, true);
        let a = reg(&mut r, 2).unwrap();
        let b = reg(&mut r, 2).unwrap();
        assert!(r.leave(a.id, &b.secret, "forged").is_err(), "another's secret");
        assert!(r.actors[&a.id].connected);
        let reason = format!(
            "env `gym:X` #1 raised in step: RuntimeError: boom\x1b[2J{}",
            "y".repeat(2000)
        );
        r.leave(a.id, &a.secret, &reason).unwrap();
        assert_eq!(r.counters.lost_actors.get(), 1);
        let row = r.rows().into_iter().find(|row| row.id == a.id).unwrap();
        assert!(!row.connected);
        assert!(row
            .left_reason
            .starts_with("env `gym:X` #1 raised in step: RuntimeError: boom[2J"));
        assert_eq!(row.left_reason.chars().count(), MAX_REASON_CHARS);
        let survivor = r.rows().into_iter().find(|row| row.id == b.id).unwrap();
        assert_eq!(survivor.slices.len(), 2, "the survivor adopted the leaver's slice");
        assert!(survivor.left_reason.is_empty());
    }
}
