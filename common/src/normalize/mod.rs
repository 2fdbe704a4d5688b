//! Observation and reward normalisation equivalent to Stable-Baselines3's `VecNormalize`,
//! which the paper's rl-zoo settings switch on for MuJoCo (`normalize: true`), ARCHITECTURE.md, "Environments".
//!
//! ```text
//! o' = clip((o − μ_o) / sqrt(σ²_o + 1e−8), −10, 10)
//! R ← γ·R + r;   r' = clip(r / sqrt(σ²_R + 1e−8), −10, 10);   R ← 0 where done
//! ```
//! with running (μ, σ²) of the observations and of the discounted return R, updated by the
//! parallel-moments formula on every vectorised step.
//!
//! # Layout
//! - [`running_mean_std`]: [`RunningMeanStd`], SB3's running moments, with `merge`.
//! - [`vec_normalize`]: [`VecNormalize`], the wrapper state (moments, returns, clips).
//! - [`stats`]: [`NormStats`], the moments a distributed run reports, merges and broadcasts.
pub mod running_mean_std;
pub mod stats;
pub mod vec_normalize;

pub use running_mean_std::RunningMeanStd;
pub use stats::NormStats;
pub use vec_normalize::VecNormalize;
