//! Minibatch losses (paper eq. 45, ARCHITECTURE.md, "Losses"): SOAP's option-weighted clipped surrogate on the joint
//! option
//! policy `p = π_θ·π_ψ` with the GOA advantage, PPOEM's posterior-weighted surrogate, and PPO.
//!
//! # Layout
//! - [`batch`]: [`Minibatch`], [`LossCoefs`], [`LossOutput`], [`LossError`].
//! - [`stats`]: [`LossStats`], the logged loss scalars of a minibatch or an update.
//! - [`normalize`]: [`normalize_adv`], SB3 advantage normalisation.
//! - [`soap`]: the SOAP loss, [`soap_loss`].
//! - [`ppoem`]: the PPOEM loss, [`ppoem_loss`].
//! - [`ppo`]: the PPO loss, [`ppo_loss`].
//! - [`ppoc`]: the PPOC loss as the authors' final code trains it, [`ppoc_loss`] (sub-policy PPO,
//!   option policy and its entropy, termination with a deliberation margin).
//! - [`ppoc_shared_beta`]: this project's PPOC variant (`options.ppoc_variant = "soap-rl"`).
//! - [`ppoc_variant`]: [`PpocVariant`] and [`PpocBaseline`], which PPOC loss trains.
//! - `taken_option`: PPO on the taken option's sub-policy, the part both PPOC forms share.
//! - [`dac`]: the DAC loss, [`dac_loss`] (PPO in the low and in the high MDP).
//! - [`recurrent_ppo`]: `ppo-lstm`'s loss on padded sequences, [`recurrent_ppo_loss`].
pub mod batch;
pub mod dac;
pub mod normalize;
pub mod ppo;
pub mod ppoc;
pub mod ppoc_shared_beta;
pub mod ppoc_variant;
pub mod ppoem;
pub mod recurrent_ppo;
pub mod soap;
pub mod stats;
mod taken_option;

#[cfg(test)]
mod tests;

pub use batch::{LossCoefs, LossError, LossOutput, Minibatch};
pub use dac::dac_loss;
pub use normalize::normalize_adv;
pub use ppo::{ppo_loss, ppo_loss_on};
pub use ppoc::ppoc_loss;
pub use ppoc_variant::{PpocBaseline, PpocVariant};
pub use ppoem::ppoem_loss;
pub use recurrent_ppo::{recurrent_ppo_loss, SequenceBatch};
pub use soap::soap_loss;
pub use stats::LossStats;
