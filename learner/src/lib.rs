//! The soap-rl learner: backward pass, SOAP/PPOEM/PPO updates, checkpoints, training loop.
//!
//! # Layout
//! - [`cli`]: the `learner` command line → a validated config.
//! - [`agent`]: parameters, model and optimiser.
//! - [`targets`]: the backward pass over a rollout (GAE per option, GOA, PPOEM posterior).
//! - [`minibatch`]: gathering samples into candle tensors.
//! - [`update`]: epochs × minibatches of the algorithm's loss.
//! - [`checkpoint`]: atomic save/restore of everything a bit-exact resume needs.
//! - [`progress`], [`summary`]: `progress.csv`, the console ETA line, `summary.json`.
//! - [`train_local`]: the single-machine loop (acting in-process).
pub mod agent;
pub mod checkpoint;
pub mod cli;
pub mod evaluate_cli;
pub mod minibatch;
pub mod progress;
pub mod serve;
pub mod status_cli;
pub mod summary;
pub mod targets;
pub mod train_local;
pub mod update;
