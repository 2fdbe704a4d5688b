//! The environment contract (gymnasium semantics): the [`Environment`] trait and what a step
//! takes and returns. Concrete envs implement it; the registry of built-in envs by id is
//! the `registry` module.
//!
//! One episode is `obs_0 = reset(seed)`, then `(obs_{t+1}, r_t, terminated_t, truncated_t) =
//! step(a_t)` until `terminated_t ∨ truncated_t`; after that only `reset` is allowed.
//! `terminated` means the MDP reached an absorbing state (bootstrap with 0), `truncated` means
//! a time limit cut the episode (bootstrap with V(final obs)), exactly as gymnasium ≥ 0.26.
use super::error::EnvError;
use super::render::Frame;
use super::space::Space;

/// An action handed to an environment; borrowing keeps continuous actions allocation-free.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action<'a> {
    /// Index into a `Space::Discrete` action space.
    Discrete(usize),
    /// A point of a `Space::Box` action space, `raw_dim` long.
    Continuous(&'a [f32]),
}

/// What one step returns besides the observation (the observation goes into the caller's
/// buffer so stepping never allocates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepOutcome {
    /// r_t, kept in f64 like gymnasium's Python floats; trajectories narrow it to f32.
    pub reward: f64,
    /// The episode reached a terminal state: the bootstrap value after this step is 0.
    pub terminated: bool,
    /// A time limit ended the episode: bootstrap from the final observation's value.
    pub truncated: bool,
    /// The game beneath the training episode, for envs whose reported episode differs from
    /// the one the agent trains on (Atari: a lost life ends the training episode, the game
    /// goes on; SB3's Monitor, placed below its Atari wrappers, reports whole games with raw
    /// scores). None for every other env: the reported episode is the training episode.
    pub game: Option<GameStep>,
}

/// What one agent step did to the game under the training episode (see [`StepOutcome::game`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GameStep {
    /// The raw (unclipped) game reward of this step: what an episode's reported score sums.
    pub score: f64,
    /// The game itself ended (game over or the emulator's own time limit), not just a life.
    pub over: bool,
}

impl StepOutcome {
    /// `terminated ∨ truncated`: the episode is over and the env must be reset.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// One environment. Observations are written into a caller-owned flat f32 buffer of
/// `observation_space().raw_dim()` values (discrete observations as their index cast to f32).
pub trait Environment {
    /// The set observations are drawn from; fixed for the env's lifetime.
    fn observation_space(&self) -> Space;
    /// The set actions must be drawn from; fixed for the env's lifetime.
    fn action_space(&self) -> Space;
    /// gymnasium reset: `seed` re-seeds the env's own RNG (Some) or continues it (None), then
    /// starts a new episode and writes its first observation into `obs`.
    ///
    /// # Panics
    /// If `obs.len()` differs from `observation_space().raw_dim()` (a buffer sized by the
    /// caller from the space, i.e. a programming error, like `copy_from_slice`).
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]);
    /// gymnasium step: applies `action`, writes the next observation into `obs`.
    /// Stepping after a terminal/truncated step without reset is an error
    /// ([`EnvError::NeedsReset`]); so are invalid actions and a wrongly sized `obs`; on error
    /// the env state is unchanged.
    fn step(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepOutcome, EnvError>;
    /// A picture of the current state (for evaluation videos), or None when the env has no
    /// picture (a native MuJoCo env, a gymnasium env made without `render_mode="rgb_array"`).
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        Ok(None)
    }
    /// An error the last `reset` hit (`reset` itself cannot fail for native envs; a bridged
    /// env's Python exception is kept here for the vector env to report).
    fn take_error(&mut self) -> Option<EnvError> {
        None
    }
    /// Set once on an env restored from a checkpoint without its state (a bridged env): the
    /// seed to reset it with before its next step. `member` is its (index, size) in the vector
    /// env it belongs to, for rebuilding it where that member lives.
    fn take_restart_seed(&mut self, member: (usize, usize)) -> Option<u64> {
        let _ = member;
        None
    }
    /// `[C, H, W]` of the observation when it is a channel-first image stack (an Atari env's
    /// `[4, 84, 84]`, raw 0..255 values): the policy then reads it through a NatureCNN (SB3's
    /// CnnPolicy); None for flat vectors.
    fn image_shape(&self) -> Option<[usize; 3]> {
        None
    }
    /// How many consecutive frames one observation stacks (oldest first); 1 when unstacked.
    fn frame_stack(&self) -> usize {
        1
    }
    /// Whether steps carry [`StepOutcome::game`], i.e. the reported episodes are games rather
    /// than training episodes. Fixed for the env's lifetime.
    fn reports_games(&self) -> bool {
        false
    }
}
