//! Optimisation: Adam `θ ← θ − lr·m̂/(√v̂ + ε)` with a checkpointable state, global
//! gradient-norm clipping, and rl-zoo style hyperparameter schedules.
//!
//! # Layout
//! - [`flat`]: [`FlatParams`], every parameter in one buffer: the canonical copy, of which the
//!   candle model's variables are a view.
//! - [`adam`]: [`Adam`] over that buffer (both learner paths), [`AdamConfig`], [`AdamState`],
//!   [`sorted_vars`].
//! - [`clip`]: global gradient-norm clipping, [`clip_grad_norm`], in each path's [`NormSum`] order.
//! - [`error`]: [`OptimError`], what the optimiser and the clipping can fail with.
//! - [`schedule`]: [`Schedule`] (`"3e-4"`, `"lin_3e-4"`), [`ScheduleError`].
pub mod adam;
pub mod clip;
pub mod error;
pub mod flat;
pub mod schedule;

pub use adam::{sorted_vars, Adam, AdamConfig, AdamState};
pub use clip::{clip_grad_norm, NormSum};
pub use error::OptimError;
pub use flat::FlatParams;
pub use schedule::{Schedule, ScheduleError};
