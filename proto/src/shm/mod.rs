//! Same-host data plane over iceoryx2 shared memory (ARCHITECTURE.md, "Overview", "Distribution", "Reliability and
//! security").
//!
//! Payloads are opaque bytes: trajectory chunks from actors to the learner, weights from the
//! learner to actors (encoded elsewhere). Each run has its own services,
//! `soap/<run_id>/{traj,weights,wake}`, created by the learner before any actor registers.
//! An actor on another host or in another IPC namespace gets [`ShmError::RunNotFound`] from
//! [`ShmActor::open`] and falls back to gRPC.
//!
//! Guarantees while both sides live: no chunk is lost silently (a send either reaches the
//! learner or returns an error), and the newest weights reach every actor, including one
//! that joins late. Neither side blocks forever on a dead peer.
//!
//! Not guaranteed: chunks an actor sent but the learner had not yet received when the actor
//! dropped its [`ShmActor`] are discarded by iceoryx2 0.10, so an actor that exits on purpose
//! first waits for the learner's acknowledgement on the control plane (in sync mode, the next
//! weights version). A `kill -9`'d actor's queued chunks stay readable until the learner's
//! [`ShmLearner::cleanup_dead_nodes`] removes its ports.
//!
//! # Layout
//! - [`config`]: [`ShmConfig`], the limits both sides agree on.
//! - `services`: the three services' names and settings, shared by both sides.
//! - [`learner`]: [`ShmLearner`], subscriber of chunks and publisher of weights.
//! - [`actor`]: [`ShmActor`], publisher of chunks and subscriber of weights.
//! - [`error`]: [`ShmError`], what can go wrong and what to do about it.
pub mod actor;
pub mod config;
pub mod error;
pub mod learner;
mod services;

pub use actor::ShmActor;
pub use config::ShmConfig;
pub use error::ShmError;
pub use learner::ShmLearner;
