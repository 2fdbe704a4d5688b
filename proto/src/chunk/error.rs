//! Why an inbound chunk was refused. Each variant names the field and the first offending
//! value, so the refusal (sent back as `INVALID_ARGUMENT` with this `Display`) tells the
//! sender exactly what to fix.
use crate::norm::NormError;
use std::ops::Range;

/// A chunk that does not fit the run, its sender or the value bounds.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChunkError {
    /// Acted with a weights version the learner has not published yet.
    #[error("version {version} is from the future (the learner is at {current})")]
    FutureVersion {
        /// The chunk's version.
        version: u64,
        /// The learner's.
        current: u64,
    },
    /// Covers envs other than the ones its sender holds.
    #[error("envs {first_env}..{} do not match the registered {}..{}", first_env + *n_envs as u64, want.start, want.end)]
    EnvRange {
        /// The chunk's first env.
        first_env: u64,
        /// The chunk's env count.
        n_envs: u32,
        /// The sender's envs.
        want: Range<usize>,
    },
    /// A field (or `n_steps`) of the wrong length.
    #[error("{field} has {got} values, expected {want}")]
    Shape {
        /// The field.
        field: &'static str,
        /// Its length.
        got: usize,
        /// The length the run's spec implies.
        want: usize,
    },
    /// A recurrent state at the stream start (`state0`) of the wrong length: the run's
    /// algorithm carries `state_dim` floats per env (0 for feed-forward ones).
    #[error("state0 has {got} values, expected {n_envs} envs × {state_dim} (the run's recurrent state per env)")]
    State0 {
        /// Its length.
        got: usize,
        /// The chunk's envs.
        n_envs: usize,
        /// Floats of state per env.
        state_dim: usize,
    },
    /// NaN or ±∞.
    #[error("{field}[{index}] is not finite")]
    NotFinite {
        /// The field.
        field: &'static str,
        /// Flat index of the value.
        index: usize,
    },
    /// Finite but outside the field's bound (see [`super::bounds`]).
    #[error("{field}[{index}] = {value} is outside [{min}, {max}]")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// Flat index of the value.
        index: usize,
        /// The value.
        value: f32,
        /// Lowest allowed.
        min: f32,
        /// Highest allowed.
        max: f32,
    },
    /// A probability outside [0, 1].
    #[error("{field}[{index}] = {value} is not a probability")]
    NotAProbability {
        /// `zeta` or `psi`.
        field: &'static str,
        /// Flat index of the value.
        index: usize,
        /// The value.
        value: f32,
    },
    /// A distribution (ζ_t, or a row of Ψ_t) that does not sum to 1.
    #[error("{field} row {row} sums to {sum}, not 1")]
    RowSum {
        /// `zeta` or `psi`.
        field: &'static str,
        /// Row (of n values).
        row: usize,
        /// Its sum.
        sum: f32,
    },
    /// A done flag that is neither 0 nor 1.
    #[error("{field}[{index}] is {value} (flags are 0 or 1)")]
    Flags {
        /// `terminated`, `truncated` or `game_over`.
        field: &'static str,
        /// Step index.
        index: usize,
        /// The byte.
        value: u8,
    },
    /// A game that ended on a step that is not done (neither terminated nor truncated).
    #[error("game_over[{index}] is set but the step is not done")]
    GameOverWithoutDone {
        /// Step index.
        index: usize,
    },
    /// Observations sent both as f32s (`obs`) and as frames (`frames`): one encoding only.
    #[error("observations sent twice: {obs} obs values and {frames} frames bytes (one of them must be empty)")]
    ObsTwice {
        /// Values in `obs`.
        obs: usize,
        /// Bytes in `frames`.
        frames: usize,
    },
    /// Not an action of the run's discrete space.
    #[error("actions[{index}] = {value} is not a discrete action below {n_actions}")]
    Action {
        /// Step index.
        index: usize,
        /// The value.
        value: f32,
        /// Actions of the space.
        n_actions: usize,
    },
    /// DAC's `state0` of an env is neither the one-hot of an option nor all zeros.
    #[error("state0 of env {env} is not a one-hot option or all zeros: {values:?}")]
    StateOption {
        /// Env index within the chunk.
        env: usize,
        /// Its state0 values.
        values: Vec<f32>,
    },
    /// The normaliser report is missing, unexpected or implausible.
    #[error("normaliser report: {0}")]
    NormReport(#[from] NormReportError),
}

/// What is wrong with a chunk's normaliser report.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NormReportError {
    /// The run normalises (`ppo.normalize`) but the chunk has no report.
    #[error("missing, but this run normalises (ppo.normalize)")]
    Missing,
    /// The run does not normalise but the chunk has a report.
    #[error("present, but this run does not normalise")]
    Unexpected,
    /// Not a set of moments.
    #[error(transparent)]
    Structure(#[from] NormError),
    /// Moments of the wrong dimension.
    #[error("{part} has dimension {got}, expected {want}")]
    Dim {
        /// `obs` or `ret`.
        part: &'static str,
        /// Dimension sent.
        got: usize,
        /// The env's (`obs`) or 1 (`ret`).
        want: usize,
    },
    /// A count that is not positive or exceeds the samples the chunk can have seen.
    #[error("{part} count {count} is not in (0, {max}]")]
    Count {
        /// `obs` or `ret`.
        part: &'static str,
        /// The count sent.
        count: f64,
        /// The chunk's steps plus its envs' first resets.
        max: f64,
    },
    /// A non-finite mean or variance.
    #[error("{part} moment {index} is not finite")]
    NotFinite {
        /// `obs` or `ret`.
        part: &'static str,
        /// Component.
        index: usize,
    },
    /// |mean| above its bound.
    #[error("{part} mean[{index}] = {value} exceeds ±{bound}")]
    Mean {
        /// `obs` or `ret`.
        part: &'static str,
        /// Component.
        index: usize,
        /// The value.
        value: f64,
        /// The bound.
        bound: f64,
    },
    /// A variance below 0 or above its bound.
    #[error("{part} var[{index}] = {value} is outside [0, {bound}]")]
    Var {
        /// `obs` or `ret`.
        part: &'static str,
        /// Component.
        index: usize,
        /// The value.
        value: f64,
        /// The bound.
        bound: f64,
    },
}
