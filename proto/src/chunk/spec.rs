//! What a chunk of a run must look like, and what the learner expects of one sender.
use soap_common::trajectory::RolloutShape;
use std::ops::Range;

/// The run-wide shape of every chunk: both ends derive it from the run's env and config.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChunkSpec {
    /// Options n.
    pub n_options: usize,
    /// f32s per observation.
    pub obs_dim: usize,
    /// f32s per action.
    pub act_dim: usize,
    /// Discrete actions, or `None` for a Box action space.
    pub n_actions: Option<usize>,
    /// Steps per env per chunk (`ppo.n_steps`).
    pub chunk_steps: usize,
    /// The run normalises (`ppo.normalize`): chunks then carry raw rewards and a normaliser
    /// report, and must not otherwise.
    pub normalize: bool,
    /// f32s of per-env acting state each chunk carries in `state0` (0: none; DAC: n; `ppo-lstm`:
    /// 4H, the LSTM states).
    pub state_dim: usize,
    /// `state0` holds a one-hot option per env, or zeros at an episode start (DAC's z_{−1}).
    pub state_one_hot: bool,
    /// Frames per observation when the run's observations are frame stacks (Atari: 4), 0 or
    /// 1 otherwise: chunks may then carry each frame once as bytes (`frames`) instead of the
    /// f32 stacks, and must not otherwise.
    pub frame_stack: usize,
    /// The run's env reports games ([`soap_envs::VecEnv::reports_games`]): chunks then
    /// carry the game scores (`raw_reward`) and game ends (`game_over`), and must not otherwise.
    pub games: bool,
}

impl ChunkSpec {
    /// The rollout shape of a chunk of `n_envs` env streams.
    pub fn shape(&self, n_envs: usize) -> RolloutShape {
        RolloutShape {
            n_envs,
            n_steps: self.chunk_steps,
            n_options: self.n_options,
            obs_dim: self.obs_dim,
            act_dim: self.act_dim,
            state_dim: self.state_dim,
            frame_stack: self.frame_stack,
        }
    }
}

/// What the learner knows about one chunk's sender when it arrives.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Expect {
    /// The global envs the sender holds.
    pub envs: Range<usize>,
    /// The learner's current weights version (no chunk can be newer).
    pub version: u64,
}
