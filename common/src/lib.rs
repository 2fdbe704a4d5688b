//! soap-rl common crate: the schema-and-math crate that `actor` and `learner` share.
//!
//! # Layout
//! - [`algo`]: one module per learning algorithm and the registry [`algo::of`].
//! - [`config`]: hyperparameters (SB3 names, the paper's defaults) and layered loading.
//! - [`trajectory`]: the rollout format actors record (ARCHITECTURE.md, "What a step records").
//! - [`acting`]: the acting loop: batched inference, ζ tracking, rollout collection.
//! - [`option_math`]: the causal option forward (ζ, α), SOAP GAE per option, GOA, PPOEM posterior,
//!   and [`option_math::Targets`], the learner's backward pass over a rollout.
//! - [`model`]: the candle option policy (per-option heads, option values, transition model).
//! - [`loss`]: what the minibatch losses share (each algorithm's own is in [`algo`]).
//! - [`layers`]: the f32 linear layers and trunks of the acting mirror and the fast learner, with
//!   their one-sample and GEMM minibatch kernels.
//! - [`fast`]: the fast learner path: hand-written forward/backward of those losses on a flat buffer.
//! - [`normalize`]: SB3 `VecNormalize`-equivalent observation/reward normalisation.
//! - [`optim`]: Adam with a checkpointable state, gradient-norm clipping, schedules.
//! - [`timing`]: [`timing::PhaseTimes`], where a run's time goes.
pub mod acting;
pub mod algo;
pub mod config;
pub mod fast;
pub mod layers;
pub mod loss;
pub mod model;
pub mod normalize;
pub mod optim;
pub mod option_math;
pub mod timing;
pub mod trajectory;

pub use candle_core;
pub use candle_nn;
