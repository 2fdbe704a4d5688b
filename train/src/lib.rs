//! soap-train, the training service: SOAP/PPOEM/PPO updates, checkpoints, the training loop and
//! the distributed learner's server; the `learner` binary (soap-learner) drives it.
//!
//! # Layout
//! - [`cli`]: the training flags of `learner` → a validated config.
//! - [`agent`]: parameters, model and optimiser.
//! - [`engine`]: the minibatch step, candle autograd or the fast path (`--backend`, `--threads`).
//! - [`update`]: epochs × minibatches of the algorithm's loss; [`recurrent`]: `ppo-lstm`'s
//!   sequence minibatches.
//! - [`checkpoint`]: atomic save/restore of everything a bit-exact resume needs.
//! - [`logging`]: the `tracing` subscriber, written around the progress bars on stderr.
//! - [`progress`], [`summary`]: `progress.csv`, the console ETA line, `summary.json`;
//!   [`run_file`]: how every run-dir file is written (aside, fsync, rename; no links followed).
//! - [`run`]: the training loop, the same for every run; [`source`]: where its rollouts come
//!   from (in-process acting or actor processes); [`shutdown`]: signals → cancellation.
//! - [`evaluation`]: the deterministic policy evaluated during training on a background thread
//!   (`--eval-every`: eval.csv, TensorBoard's `eval/*`, the best checkpoint).
//! - [`tensorboard`]: SB3's scalars as TensorBoard event files in the run directory.
//! - [`serve`]: the distributed side: gRPC service and server, shm bridge, registry, batches.
//! - [`played`]: a run's checkpoint loaded for playing (`learner eval`, `learner inspect`).
pub mod agent;
pub mod checkpoint;
pub mod cli;
pub mod engine;
pub mod evaluation;
pub mod logging;
pub mod played;
pub mod progress;
pub mod recurrent;
pub mod run;
pub mod run_file;
pub mod serve;
pub mod shutdown;
pub mod source;
pub mod summary;
pub mod tensorboard;
pub mod update;
