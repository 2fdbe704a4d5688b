//! [`EnvError`], what can go wrong when building or driving an environment, and
//! [`KNOWN_ENV_IDS`], the ids its unknown-id message lists.
use super::space::Space;

/// The ids and id patterns `make_env` understands, for [`EnvError::UnknownId`]'s
/// message and `--help`.
pub const KNOWN_ENV_IDS: &str = "corridor-l{L} (L >= 1, no leading zeros), CartPole-v1, \
    HalfCheetah-v5, Hopper-v5, Walker2d-v5, Ant-v5, Humanoid-v5, Swimmer-v5, Reacher-v5, gym:ID (any gymnasium id)";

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
