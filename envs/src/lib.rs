//! Environments by id, gymnasium semantics, and SB3-style vectorised stepping (ARCHITECTURE.md, "Environments").
//!
//! `obs_0 = reset(seed)`, `(obs_{t+1}, r_t, terminated_t, truncated_t) = step(a_t)`.
//!
//! # Layout
//! - [`space`]: `Space` (Discrete / Box), raw and feature widths.
//! - [`environment`]: the `Environment` trait, `Action`, `StepOutcome`, `GameStep`.
//! - [`error`]: `EnvError`, and `KNOWN_ENV_IDS` its unknown-id message lists.
//! - [`registry`]: `EnvKind` over every built-in env, and `make_env` by id.
//! - [`corridor`]: `corridor-l{L}`, the paper's memory task.
//! - [`cartpole`]: `CartPole-v1`, bit-exact with gymnasium 1.x.
//! - [`mujoco`]: the gymnasium v5 MuJoCo envs (`HalfCheetah-v5`, ...; cargo feature `mujoco`).
//! - [`gym`]: `gym:ID`, any gymnasium env through an embedded CPython (cargo feature `gym`).
//! - [`frame_stack`]: `FrameStack`, the last k frames as one observation (SB3 `VecFrameStack`).
//! - [`render`]: `Frame`, pictures of an env's state for evaluation videos.
//! - [`vec_env`]: `VecEnv`, auto-reset, final observations, episode statistics.
//! - [`numpy_random`]: numpy's `PCG64(SeedSequence(seed))`, the RNG of gymnasium's resets.
//! - [`exact_float`]: bit-exact serde for float state in checkpoints.
pub mod cartpole;
pub mod corridor;
pub mod environment;
pub mod error;
pub mod exact_float;
pub mod frame_stack;
pub mod gym;
pub mod mujoco;
pub mod numpy_random;
pub mod registry;
pub mod render;
pub mod space;
pub mod vec_env;

pub use cartpole::{CartPole, CARTPOLE_MAX_EPISODE_STEPS};
pub use corridor::{Corridor, CorridorCell};
pub use environment::{Action, Environment, GameStep, StepOutcome};
pub use error::{EnvError, KNOWN_ENV_IDS};
pub use frame_stack::FrameStack;
pub use registry::{make_env, EnvKind};
pub use render::Frame;
pub use space::{discrete_index, Space};
pub use vec_env::{EpisodeInfo, VecEnv, VecStep};
