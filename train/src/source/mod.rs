//! Where a run's rollouts come from. The training loop ([`crate::run`]) is the same for every
//! source: it asks for the next rollout, updates, publishes the new weights and checkpoints;
//! only acting differs.
//!
//! - [`local::InProcess`]: the learner's own [`Collector`](soap_common::acting::Collector)
//!   steps the envs between updates.
//! - [`remote::Actors`]: actor processes step them and stream chunks over gRPC or shared
//!   memory; the source serves them, assembles their chunks into rollouts and broadcasts
//!   weights.
pub mod local;
pub mod remote;

use crate::agent::Agent;
use crate::checkpoint::SourceState;
use crate::serve::Progress;
use anyhow::Result;
use soap_common::timing::PhaseTimes;
use soap_common::trajectory::Rollout;
use soap_envs::EpisodeInfo;

/// One rollout ready for an update, with the episodes that finished in its steps.
pub struct Collected<'a> {
    /// `n_steps × n_envs` steps, env-major, of the weights version(s) recorded in it.
    pub rollout: &'a Rollout,
    /// Episodes that ended inside these steps (their returns count once trained on).
    pub episodes: &'a [EpisodeInfo],
}

/// A supplier of rollouts for the training loop.
pub trait RolloutSource {
    /// The next rollout, acted with the weights of the last [`RolloutSource::publish`]; `None`
    /// when the run was asked to stop (a signal) before one was complete.
    fn next(&mut self) -> Result<Option<Collected<'_>>>;

    /// Makes weights `version` of `agent` the ones acting from now on.
    fn publish(&mut self, agent: &Agent, version: u64) -> Result<()>;

    /// The loop's figures after an update (shown by `Status` when actors can ask for them).
    fn report(&mut self, _progress: &Progress) {}

    /// The seconds acting spent per phase since the last call, where the source measures them
    /// (in-process: `env_s` and `policy_s`); the loop itself times `acting_s`.
    fn take_times(&mut self) -> PhaseTimes {
        PhaseTimes::default()
    }

    /// What a checkpoint keeps of the source.
    fn state(&self) -> SourceState;

    /// Ends acting: every thread or process the source started is stopped, and when `finished`
    /// (the run reached its step budget) actors hear that the run is over and exit. Otherwise
    /// (an error, a signal) they only lose the connection and keep reconnecting, so a learner
    /// that is restarted and resumes finds them again. Called once on every path out of the
    /// loop, errors included, so a failed run never leaves a thread blocked.
    fn close(&mut self, agent: &Agent, version: u64, finished: bool);
}
