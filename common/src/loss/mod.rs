//! What every minibatch loss shares (paper eq. 45, ARCHITECTURE.md, "Losses"): the minibatch and
//! the coefficients it is trained with, the logged scalars, SB3's advantage normalisation and
//! the config values that pick a PPOC loss. Each algorithm's own loss lives in its module of
//! [`crate::algo`] (SOAP's option-weighted clipped surrogate on the joint option policy
//! `p = π_θ·π_ψ` with the GOA advantage, PPOEM's posterior-weighted surrogate, PPO, PPOC, DAC and
//! PPO-LSTM's loss on sequences).
//!
//! # Layout
//! - [`batch`]: [`Minibatch`], [`LossCoefs`], [`LossOutput`], [`LossError`].
//! - [`stats`]: [`LossStats`], the logged loss scalars of a minibatch or an update.
//! - [`normalize`]: [`normalize_adv`], SB3 advantage normalisation.
//! - [`option_fields`]: the minibatch fields SOAP's and PPOEM's losses both read.
//! - [`ppoc_variant`]: [`PpocVariant`] and [`PpocBaseline`], which PPOC loss trains.
pub mod batch;
pub mod normalize;
pub mod option_fields;
pub mod ppoc_variant;
pub mod stats;

#[cfg(test)]
mod tests;

pub use batch::{LossCoefs, LossError, LossOutput, Minibatch};
pub use normalize::normalize_adv;
pub use ppoc_variant::{PpocBaseline, PpocVariant};
pub use stats::LossStats;
