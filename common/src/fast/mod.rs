//! The fast learner path (ARCHITECTURE.md, "The fast learner"): the minibatch step of [`crate::loss`] on the
//! model of [`crate::model`] — forward, loss, backward, gradient clipping, Adam — by hand over one
//! flat parameter buffer, on the minibatch kernels of [`crate::layers`], data-parallel over the minibatch.
//!
//! The candle path stays the definition, the reference and the GPU path: the layers are found
//! by the candle model's checkpoint keys, and `tests/fast_equals_candle.rs` holds the losses and
//! gradients of both paths equal.
//!
//! # Layout
//! - [`net`]: [`NetPlan`] (where each layer lies in the buffer) and its [`Workspace`].
//! - [`batch`]: [`FlatBatch`], a minibatch as flat buffers (also what candle minibatches are built from).
//! - [`loss`]: the three losses' values and output gradients on a slice of a minibatch.
//! - [`synthetic`]: behaviour minibatches from a model alone (tests, benches).
//! - [`trainer`]: [`FastTrainer`], the threaded minibatch gradient over the flat buffer, and its
//!   clipping (the step is [`crate::optim::Adam`]'s, shared with the candle path).
pub mod batch;
pub mod loss;
pub mod net;
pub mod synthetic;
pub mod trainer;

pub use batch::FlatBatch;
pub use net::{NetPlan, Workspace};
pub use trainer::{FastLoss, FastTrainer};

use thiserror::Error;

use crate::model::ModelError;
use crate::optim::OptimError;

/// What the fast path can fail with; minibatches come from actors, so they are checked.
#[derive(Debug, Error)]
pub enum FastError {
    /// A discrete action that is not an index of the action space.
    #[error("discrete action {action} is not an index in 0..{k}")]
    Action {
        /// The action as recorded.
        action: f32,
        /// Number of actions.
        k: usize,
    },
    /// A minibatch buffer of the wrong length.
    #[error("minibatch field {field} has {got} values, expected {expected}")]
    Batch {
        /// Field name.
        field: &'static str,
        /// Values received.
        got: usize,
        /// Values the spec implies.
        expected: usize,
    },
    /// A parameter buffer of another model.
    #[error("the parameter buffer has {got} values, the model {expected}")]
    Params {
        /// Values given.
        got: usize,
        /// Values of the model the trainer was built for.
        expected: usize,
    },
    /// PPO needs a one-option model.
    #[error("PPO needs n_options = 1, the model has n_options = {0}")]
    Options(usize),
    /// The minibatch is empty.
    #[error("empty minibatch")]
    Empty,
    /// An algorithm the fast path does not implement (PPOC, DAC: candle only).
    #[error("the fast path covers soap, ppoem and ppo, not {0} (it trains on the candle path)")]
    Algo(crate::config::Algo),
    /// The fast path has no LSTM: `ppo-lstm` trains on the candle path (docs/comparison-algorithms.md, "Training
    /// through time").
    #[error("the fast backend does not implement ppo-lstm's LSTM (it trains on candle)")]
    Recurrent,
    /// The worker threads could not be started.
    #[error("cannot start {threads} learner threads: {reason}")]
    Threads {
        /// Threads asked for.
        threads: usize,
        /// The pool builder's error.
        reason: String,
    },
    /// The parameters do not fit the spec.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// Reading or writing parameters or optimiser state failed.
    #[error(transparent)]
    Optim(#[from] OptimError),
}
