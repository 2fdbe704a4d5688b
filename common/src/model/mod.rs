//! The option policy (ARCHITECTURE.md, "The option policy network"; paper eq. 17): `p_Θ(a, z' | s, z) = π_θ(a | s, z)
//! · π_ψ(z' | s, a, z)` and
//! the option values `V_φ(s, z)`, in candle for training and as a plain-f32 mirror for acting.
//!
//! # Layout
//! - [`spec`]: [`PolicySpec`] (sizes, spaces), [`ActionKind`], [`ModelError`].
//! - [`init`]: seeded orthogonal or PyTorch-default initialisation and the named-parameter factory.
//! - [`activation`]: [`Activation`] (tanh through one `exp`, or ReLU), shared by the candle model and the mirror.
//! - [`layout`]: [`NetLayout`], the network as named layers, read by every backend.
//! - [`mlp`]: the MLP trunk.
//! - [`device`]: [`DeviceChoice`], the CPU or a CUDA GPU for the learner's candle model.
//! - [`nature_cnn`]: [`nature_cnn::NatureCnn`], the image features extractor of CnnPolicy, and
//!   [`nature_cnn::CnnLayout`], its layers as data; `cnn_infer`: the acting mirror's extractor.
//! - `named_tensor`: a checkpoint's tensors by name, checked against the spec's shapes.
//! - [`transition`]: π_ψ with its feature mixer and switch gate; action embeddings.
//! - [`option_critic`]: π_Ω(z|s) and the termination β of PPOC and DAC ([`OptionCriticHeads`]).
//! - [`option_policy`]: [`OptionPolicy`], the candle model.
//! - [`infer`]: [`InferenceNet`] / [`ActOut`], the allocation-free f32 forward for actors, on the
//!   one-sample kernels of [`crate::layers`].
//! - [`lstm_cell`], [`lstm_policy`]: `ppo-lstm`'s torch-compatible LSTM and the actor/critic
//!   LSTM pair in candle; [`lstm_infer`]: their f32 mirror (docs/comparison-algorithms.md, "PPO-LSTM").
pub mod activation;
mod cnn_infer;
pub mod device;
pub mod infer;
pub mod init;
pub mod layout;
pub mod lstm_cell;
pub mod lstm_infer;
pub mod lstm_policy;
pub mod mlp;
pub mod named_tensor;
pub mod nature_cnn;
pub mod option_critic;
mod option_critic_infer;
pub mod option_policy;
pub mod spec;
pub mod transition;

#[cfg(test)]
mod tests;

pub use activation::Activation;
pub use device::{DeviceChoice, DeviceError};
pub use infer::{ActOut, InferenceNet};
pub use layout::NetLayout;
pub use option_critic::OptionCriticHeads;
pub use option_policy::OptionPolicy;
pub use spec::{ActionKind, Features, ModelError, OptionCritic, PolicySpec};
pub use transition::TransitionModel;
