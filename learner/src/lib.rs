//! The soap-rl learner: backward pass, SOAP/PPOEM/PPO updates, checkpoints, training loop.
//!
//! # Layout
//! - [`cli`]: the `learner` command line → a validated config.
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
//! - [`serve`]: the distributed side: gRPC service and server, shm bridge, registry, batches.
//! - [`status_cli`], [`evaluate_cli`]: the `learner status` and `learner eval` subcommands.
//! - [`sweep`]: `learner sweep`, grids of runs with their table; [`plot`]: learning-curve PNGs.
pub mod agent;
pub mod checkpoint;
pub mod cli;
pub mod engine;
pub mod evaluate_cli;
pub mod inspect_cli;
pub mod logging;
pub mod played;
pub mod plot;
pub mod progress;
pub mod recurrent;
pub mod run;
pub mod run_file;
pub mod serve;
pub mod shutdown;
pub mod source;
pub mod status_cli;
pub mod summary;
pub mod sweep;
pub mod tensorboard;
pub mod update;
