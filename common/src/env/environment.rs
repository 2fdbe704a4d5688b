//! The environment contract (gymnasium semantics) and the registry of built-in envs by id.
//!
//! One episode is `obs_0 = reset(seed)`, then `(obs_{t+1}, r_t, terminated_t, truncated_t) =
//! step(a_t)` until `terminated_t ∨ truncated_t`; after that only `reset` is allowed.
//! `terminated` means the MDP reached an absorbing state (bootstrap with 0), `truncated` means
//! a time limit cut the episode (bootstrap with V(final obs)), exactly as gymnasium ≥ 0.26.
use serde::{Deserialize, Serialize};

use super::cartpole::CartPole;
use super::corridor::Corridor;
#[cfg(feature = "gym")]
use super::gym::GymEnv;
#[cfg(feature = "mujoco")]
use super::mujoco::MujocoEnv;
use super::mujoco::MujocoTask;
use super::space::Space;

/// The ids and id patterns [`make_env`] understands, for error messages and `--help`.
pub const KNOWN_ENV_IDS: &str = "corridor-l{L} (L >= 1, no leading zeros), CartPole-v1, \
    HalfCheetah-v5, Hopper-v5, Walker2d-v5, Ant-v5, Humanoid-v5, Swimmer-v5, Reacher-v5, gym:ID (any gymnasium id)";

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

/// Everything that can go wrong when building or driving an environment; every variant is a
/// caller mistake reported as a value, never a panic.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// The env id is neither a known id nor a well-formed instance of a known pattern.
    #[error("unknown env id `{id}`; known ids: {known}", known = KNOWN_ENV_IDS)]
    UnknownId {
        /// The id as given.
        id: String,
    },
    /// A MuJoCo env was requested from a build without the `mujoco` feature.
    #[error("`{id}` needs MuJoCo, which this build lacks: run `make mujoco-setup` and build with `make build` (cargo feature `mujoco`)")]
    MujocoUnavailable {
        /// The id as given.
        id: String,
    },
    /// A `gym:` env was requested from a build without the `gym` feature.
    #[error(
        "`{id}` needs the gymnasium bridge, which this build lacks: build with `make build` (cargo feature `gym`)"
    )]
    GymUnavailable {
        /// The id as given.
        id: String,
    },
    /// A `gym:` env could not be built: unknown id, a module that does not import, an
    /// unsupported space, no usable Python. One line naming it.
    #[error("gym env `{id}`: {reason}")]
    Gym {
        /// The id as given.
        id: String,
        /// What failed, in one line (the Python exception as `Type: message`).
        reason: String,
    },
    /// An env raised while stepping or resetting (a bridged env's Python exception).
    #[error("env `{id}` #{env_index} raised in {during}: {message}")]
    EnvFailed {
        /// The env id.
        id: String,
        /// The env's index in the run (global once the collector has placed it).
        env_index: usize,
        /// `reset` or `step`.
        during: &'static str,
        /// The exception, `Type: message`.
        message: String,
    },
    /// `step` was called before the first `reset`, or after a terminated/truncated step.
    #[error("the environment must be reset: step called before reset or after the episode ended")]
    NeedsReset,
    /// The action is not a member of the env's action space (wrong kind, out of range, NaN).
    #[error("invalid action {action} for action space {space:?}")]
    InvalidAction {
        /// The offending action, rendered for the message.
        action: String,
        /// The action space it should have belonged to.
        space: Space,
    },
    /// A flat buffer handed to the env has the wrong number of f32s.
    #[error("{what} buffer has {got} f32s, expected {expected}")]
    BufferLength {
        /// Which buffer ("observation", "actions", ...).
        what: &'static str,
        /// Length required by the spaces and env count.
        expected: usize,
        /// Length received.
        got: usize,
    },
    /// A constructor parameter is out of its domain (corridor length 0, zero envs, ...).
    #[error("invalid environment parameter: {reason}")]
    InvalidParameter {
        /// What was wrong, in one line.
        reason: String,
    },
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
    /// An error the last `reset` hit (`reset` itself cannot fail for native envs; a bridged
    /// env's Python exception is kept here for the vector env to report).
    fn take_error(&mut self) -> Option<EnvError> {
        None
    }
    /// Set once on an env restored from a checkpoint without its state (a bridged env): the
    /// seed to reset it with before its next step.
    fn take_restart_seed(&mut self) -> Option<u64> {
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

impl EnvError {
    /// The same error with its env index moved by `offset` (a vector env's member i is env
    /// `first + i` of the run).
    pub fn at_env(self, offset: usize) -> Self {
        match self {
            EnvError::EnvFailed {
                id,
                env_index,
                during,
                message,
            } => EnvError::EnvFailed {
                id,
                env_index: env_index + offset,
                during,
                message,
            },
            other => other,
        }
    }
}

/// Every built-in env, so a whole vector env (including RNG state) serialises into a
/// checkpoint and restores bit-for-bit.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum EnvKind {
    /// `corridor-l{L}`: the paper's memory task.
    Corridor(Corridor),
    /// `CartPole-v1`: gymnasium's classic-control cart-pole with its 500-step limit.
    CartPole(CartPole),
    /// The gymnasium v5 MuJoCo envs (`HalfCheetah-v5`, ...).
    #[cfg(feature = "mujoco")]
    Mujoco(MujocoEnv),
    /// `gym:ID`: a gymnasium env through the embedded interpreter (checkpoints keep only how
    /// to rebuild it, see [`GymEnv`]).
    #[cfg(feature = "gym")]
    Gym(GymEnv),
}

impl EnvKind {
    /// The id this env was built from, so a restored vector env can report what it runs.
    pub fn id(&self) -> String {
        match self {
            EnvKind::Corridor(env) => format!("corridor-l{}", env.length()),
            EnvKind::CartPole(_) => CARTPOLE_ID.to_owned(),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.kind().id().to_owned(),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.id().to_owned(),
        }
    }
}

impl Environment for EnvKind {
    fn observation_space(&self) -> Space {
        match self {
            EnvKind::Corridor(env) => env.observation_space(),
            EnvKind::CartPole(env) => env.observation_space(),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.observation_space(),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.observation_space(),
        }
    }

    fn action_space(&self) -> Space {
        match self {
            EnvKind::Corridor(env) => env.action_space(),
            EnvKind::CartPole(env) => env.action_space(),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.action_space(),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.action_space(),
        }
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        match self {
            EnvKind::Corridor(env) => env.reset(seed, obs),
            EnvKind::CartPole(env) => env.reset(seed, obs),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.reset(seed, obs),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.reset(seed, obs),
        }
    }

    fn step(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        match self {
            EnvKind::Corridor(env) => env.step(action, obs),
            EnvKind::CartPole(env) => env.step(action, obs),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.step(action, obs),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.step(action, obs),
        }
    }

    fn take_error(&mut self) -> Option<EnvError> {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.take_error();
        }
        None
    }

    fn take_restart_seed(&mut self) -> Option<u64> {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.take_restart_seed();
        }
        None
    }

    fn image_shape(&self) -> Option<[usize; 3]> {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.image_shape();
        }
        None
    }

    fn frame_stack(&self) -> usize {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.frame_stack();
        }
        1
    }

    fn reports_games(&self) -> bool {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.reports_games();
        }
        false
    }
}

/// The gymnasium id of the cart-pole env.
const CARTPOLE_ID: &str = "CartPole-v1";
/// Prefix of the corridor id pattern `corridor-l{L}`.
const CORRIDOR_PREFIX: &str = "corridor-l";

/// Build from an env id: `corridor-l{L}` (any L >= 1, decimal without sign or leading zeros,
/// so each corridor has exactly one id), `CartPole-v1`, the MuJoCo ids, and `gym:ID` (the
/// bridge, built with the process's [`super::gym::params`]). Unknown or malformed id ->
/// [`EnvError::UnknownId`], whose Display is one line naming the id and listing the known
/// ids/patterns. The env is not reset yet: call `reset` before `step`.
pub fn make_env(id: &str) -> Result<EnvKind, EnvError> {
    let unknown = || EnvError::UnknownId { id: id.to_owned() };
    if id == CARTPOLE_ID {
        return Ok(EnvKind::CartPole(CartPole::new()));
    }
    if let Some(task) = MujocoTask::from_id(id) {
        return make_mujoco(task);
    }
    if id.starts_with(super::gym::GYM_PREFIX) {
        if super::gym::gym_id(id).is_none() {
            return Err(unknown());
        }
        return make_gym(id);
    }
    if let Some(digits) = id.strip_prefix(CORRIDOR_PREFIX) {
        let canonical = !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) && !digits.starts_with('0');
        if !canonical {
            return Err(unknown());
        }
        let length: usize = digits.parse().map_err(|_| unknown())?;
        return Corridor::new(length).map(EnvKind::Corridor).map_err(|_| unknown());
    }
    Err(unknown())
}

/// A MuJoCo env (needs the `mujoco` feature and the assets from `make mujoco-setup`).
#[cfg(feature = "mujoco")]
fn make_mujoco(task: MujocoTask) -> Result<EnvKind, EnvError> {
    MujocoEnv::new(task).map(EnvKind::Mujoco)
}

/// Without the `mujoco` feature: a clear error naming the setup target.
#[cfg(not(feature = "mujoco"))]
fn make_mujoco(task: MujocoTask) -> Result<EnvKind, EnvError> {
    Err(EnvError::MujocoUnavailable {
        id: task.id().to_owned(),
    })
}

/// A bridged gymnasium env (needs the `gym` feature).
#[cfg(feature = "gym")]
fn make_gym(id: &str) -> Result<EnvKind, EnvError> {
    GymEnv::new(id).map(EnvKind::Gym)
}

/// Without the `gym` feature: a clear error naming the build.
#[cfg(not(feature = "gym"))]
fn make_gym(id: &str) -> Result<EnvKind, EnvError> {
    Err(EnvError::GymUnavailable { id: id.to_owned() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_ids_build_and_report_their_id() {
        for id in [
            "corridor-l1",
            "corridor-l3",
            "corridor-l20",
            "corridor-l100",
            "CartPole-v1",
        ] {
            let env = make_env(id).unwrap();
            assert_eq!(env.id(), id);
        }
        assert_eq!(make_env("corridor-l7").unwrap().observation_space(), Space::Discrete(5));
        assert_eq!(make_env("CartPole-v1").unwrap().action_space(), Space::Discrete(2));
    }

    #[test]
    fn malformed_ids_are_rejected_with_one_line_listing_known_ids() {
        for id in [
            "corridor-l0",
            "corridor-lx",
            "corridor-l",
            "corridor-l-3",
            "corridor-l+3",
            "corridor-l03",
            "corridor-l3 ",
            "corridor-l99999999999999999999999",
            "cartpole-v1",
            "CartPole-v0",
            "",
        ] {
            let err = make_env(id).unwrap_err();
            assert!(
                matches!(&err, EnvError::UnknownId { id: got } if got == id),
                "{id}: {err}"
            );
            let msg = err.to_string();
            assert!(!msg.contains('\n'), "{msg}");
            assert!(msg.contains(&format!("`{id}`")), "{msg}");
            assert!(msg.contains("corridor-l{L}") && msg.contains("CartPole-v1"), "{msg}");
        }
    }

    #[cfg(not(feature = "mujoco"))]
    #[test]
    fn mujoco_ids_without_the_feature_name_the_setup_target() {
        let msg = make_env("HalfCheetah-v5").unwrap_err().to_string();
        assert!(msg.contains("make mujoco-setup") && !msg.contains('\n'), "{msg}");
    }

    #[cfg(not(feature = "gym"))]
    #[test]
    fn gym_ids_without_the_feature_name_the_build() {
        let msg = make_env("gym:CartPole-v1").unwrap_err().to_string();
        assert!(msg.contains("feature `gym`") && !msg.contains('\n'), "{msg}");
    }

    #[test]
    fn empty_gym_ids_are_unknown() {
        for id in ["gym:", "gym: "] {
            assert!(matches!(make_env(id), Err(EnvError::UnknownId { .. })), "{id}");
        }
    }

    #[test]
    fn step_before_reset_needs_reset() {
        for id in ["corridor-l3", "CartPole-v1"] {
            let mut env = make_env(id).unwrap();
            let mut obs = vec![0.0; env.observation_space().raw_dim()];
            let err = env.step(Action::Discrete(0), &mut obs).unwrap_err();
            assert!(matches!(err, EnvError::NeedsReset), "{id}: {err}");
        }
    }

    #[test]
    fn env_kind_round_trips_through_serde_with_its_rng() {
        for id in ["corridor-l4", "CartPole-v1"] {
            let mut env = make_env(id).unwrap();
            let mut obs = vec![0.0; env.observation_space().raw_dim()];
            env.reset(Some(11), &mut obs);
            env.step(Action::Discrete(1), &mut obs).unwrap();
            let mut restored: EnvKind = serde_json::from_str(&serde_json::to_string(&env).unwrap()).unwrap();
            let (mut a, mut b) = (obs.clone(), obs.clone());
            for _ in 0..30 {
                let (ra, rb) = (
                    env.step(Action::Discrete(0), &mut a),
                    restored.step(Action::Discrete(0), &mut b),
                );
                assert_eq!(a, b);
                match (ra, rb) {
                    (Ok(x), Ok(y)) => assert_eq!(x, y),
                    (Err(_), Err(_)) => {
                        env.reset(None, &mut a);
                        restored.reset(None, &mut b);
                        assert_eq!(a, b, "{id}: RNG state restored");
                    }
                    other => panic!("{id}: diverged {other:?}"),
                }
            }
        }
    }
}
