//! Option math of SOAP and PPOEM (ARCHITECTURE.md, "The backward pass"; paper eqs. 18-43): plain, allocation-free
//! loops over slices.
//!
//! `P_t[z,z'] = π_θ(a_t|s_t,z)·π_ψ(z'|s_t,a_t,z)`, `α_t = Σ_{z,z'} ζ_t(z)·P_t[z,z']`,
//! `ζ_{t+1}(z') = Σ_z ζ_t(z)·P_t[z,z'] / α_t`; then backwards over a chunk: per-option GAE,
//! the generalised option advantage (GOA) and the PPOEM forward-backward posterior.
//!
//! Every array is row-major and time-major: a T×n array is indexed `[t*n + z]`, a T×n×n array
//! `[(t*n + z)*n + z']`. All functions are generic over [`num_traits::Float`]: f32 in training,
//! f64 in the reference-vector tests.
//!
//! # Layout
//! - [`stream`]: [`StreamInputs`], the read-only view of one environment stream of one chunk.
//! - [`error`]: [`OptionMathError`], the shape errors reported by [`StreamInputs::validate`].
//! - [`zeta`]: the causal forward ([`zeta_step`], [`zeta_forward`], [`alpha_from`]).
//! - [`option_gae`](mod@option_gae): per-option GAE shared by SOAP (weights Ψ) and PPOEM
//!   (weights C): [`option_gae()`], [`soap_gae`].
//! - [`goa`](mod@goa): the GOA backward pass of SOAP ([`goa()`]).
//! - [`ppoem`]: the PPOEM posterior (B, J, C).
//! - [`dac`](mod@dac): DAC's low- and high-MDP GAE ([`dac_gae`]) and z_{t−1} ([`previous_options`]).
//! - [`targets`]: [`Targets`], the backward pass ([`Backward`]) an algorithm asks for, over a whole rollout.
pub mod dac;
pub mod error;
pub mod goa;
pub mod option_gae;
pub mod ppoem;
pub mod stream;
pub mod targets;
pub mod zeta;

#[cfg(test)]
mod test_support;

pub use dac::{dac_gae, previous_options};
pub use error::OptionMathError;
pub use goa::goa;
pub use option_gae::{option_gae, soap_gae};
pub use ppoem::ppoem_posterior;
pub use stream::StreamInputs;
pub use targets::{Backward, Targets};
pub use zeta::{alpha_from, zeta_forward, zeta_forward_owned, zeta_step, ZetaTrace};
