//! [`OptionFields`]: the minibatch fields that SOAP's and PPOEM's losses both read, checked once
//! against the model's option count, with the behaviour policy's joint probability they both
//! take the ratio against and the mixture ratio of their diagnostics.
use candle_core::Tensor;

use super::batch::{batch_len, field, LossError, Minibatch};
use crate::model::OptionPolicy;

/// ζ, α, the value targets and the behaviour policy's joint probability of one minibatch.
pub struct OptionFields {
    /// Options n.
    pub n: usize,
    /// Minibatch size B.
    pub b: usize,
    /// ζ_t, the causal option weights (B × n).
    pub zeta: Tensor,
    /// α_t (B).
    pub alpha: Tensor,
    /// Value targets R_t[z] (B × n).
    pub returns: Tensor,
    /// `p_old[z, z'] = Ψ_old[z, z'] · π_old(a | s, z)` (B × n × n).
    pub p_old: Tensor,
}

impl OptionFields {
    /// Reads and checks the fields of `mb` for `model` (errors name the field that is off).
    pub fn read(model: &OptionPolicy, mb: &Minibatch) -> Result<Self, LossError> {
        let n = model.spec().n_options;
        let b = batch_len(mb)?;
        let dt = model.dtype();
        let zeta = field(&mb.zeta, "zeta", &[b, n], dt)?;
        let alpha = field(&mb.alpha, "alpha", &[b], dt)?;
        let log_pi_old = field(&mb.log_pi_old, "log_pi_old", &[b, n], dt)?;
        let psi_old = field(&mb.psi_old, "psi_old", &[b, n, n], dt)?;
        let returns = field(&mb.returns, "returns", &[b, n], dt)?;
        let p_old = psi_old.broadcast_mul(&log_pi_old.exp()?.unsqueeze(2)?)?;
        Ok(Self {
            n,
            b,
            zeta,
            alpha,
            returns,
            p_old,
        })
    }

    /// `Σ_{z,z'} ζ[z]·p_new[z,z'] / α` per sample (B), detached: π_new(a | history) / π_old(a | history),
    /// the ratio the approx_kl and clipfrac diagnostics read.
    pub fn mixture_ratio(&self, p_new: &Tensor) -> candle_core::Result<Tensor> {
        p_new.detach().sum(2)?.mul(&self.zeta)?.sum(1)?.div(&self.alpha)
    }
}
