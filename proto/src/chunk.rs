//! The chunk codec: [`Rollout`] ↔ [`TrajectoryChunk`], an actor's rollout of its env slice on
//! the wire, in both transports.
//!
//! [`encode`] takes everything a chunk carries (the rollout, its header, the raw rewards and
//! the normaliser report), so nothing patches the message afterwards. [`decode`] is the only
//! way back and validates while it decodes: shapes (from the field table of
//! [`soap_common::trajectory`]), finiteness, magnitude bounds ([`bounds`]), probabilities and
//! ζ/Ψ sums, flags, actions, the sender's env range and version, and the normaliser report. A
//! chunk that fails is refused whole with a [`ChunkError`] naming the first problem. The layouts
//! are the same on both sides (env-major), so each field is one move, except frame-stacked
//! observations, which travel each frame once as bytes ([`frames`]).
pub mod bounds;
mod decode;
mod encode;
mod error;
pub mod frames;
mod spec;

pub use decode::decode;
pub use encode::encode;
pub use error::{ChunkError, NormReportError};
pub use spec::{ChunkSpec, Expect};

use soap_common::normalize::NormStats;
use soap_common::trajectory::Rollout;

/// Who sent a chunk and where it sits in the sender's stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// The sender's registered id.
    pub actor_id: u64,
    /// Per actor session, from 0.
    pub seq: u64,
    /// Global index of the rollout's first env.
    pub first_env: usize,
}

/// A chunk that passed every check, as the learner uses it.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedChunk {
    /// Sender and position.
    pub header: Header,
    /// The steps (rewards normalised when the run normalises).
    pub rollout: Rollout,
    /// What episode returns are summed from, E×T, when `rollout.reward` is not it: the game
    /// scores when the run's env reports games, else the raw rewards when the run normalises;
    /// `None` when `rollout.reward` is raw.
    pub raw_reward: Option<Vec<f32>>,
    /// Where games ended, E×T, when the run's env reports games (each also a done); `None`
    /// when every done ends an episode.
    pub game_over: Option<Vec<bool>>,
    /// Normalisation moments of the chunk's data (runs with `ppo.normalize`).
    pub normalizer_report: Option<NormStats>,
}

impl DecodedChunk {
    /// The rewards the envs gave, E×T: what episode returns are summed from.
    pub fn raw_reward(&self) -> &[f32] {
        self.raw_reward.as_deref().unwrap_or(&self.rollout.reward)
    }

    /// Where episodes end, E×T: at game over when the env reports games (an Atari episode is
    /// a whole game, not one life), else at every done.
    pub fn episode_ends(&self) -> &[bool] {
        self.game_over.as_deref().unwrap_or(&self.rollout.done)
    }
}

#[cfg(test)]
mod tests;
