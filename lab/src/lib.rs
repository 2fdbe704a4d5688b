//! soap-lab, the experiment tooling around the training service: grids of runs, their tables
//! and figures, and the inspection of a trained checkpoint (ARCHITECTURE.md, "Sweeps, tables
//! and figures"). The `learner` binary exposes them as subcommands; the runs themselves are
//! `learner` processes (soap-train).
//!
//! # Layout
//! - [`cli`]: the flags of `learner sweep`, `learner plot` and `learner inspect`.
//! - [`sweep`]: `learner sweep`, a spec's grid of runs, their state, runner, progress and table.
//! - [`plot`]: learning-curve PNGs (`learner plot`, and a sweep's figures).
//! - [`inspect_cli`]: `learner inspect`, each option's policy and value per observation.
pub mod cli;
pub mod inspect_cli;
pub mod plot;
pub mod sweep;
