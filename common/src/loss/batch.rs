//! The minibatch a loss consumes, the loss coefficients, the loss output, and the shared
//! diagnostics `approx_kl = mean((r − 1) − log r)`, `clipfrac = mean(|r − 1| > ε)` (CleanRL).
//!
//! Everything in a [`Minibatch`] except the observations and actions comes from the behaviour
//! policy (ζ, α, log π_old, ψ_old, V_old) or from the backward pass (returns, advantages), so it
//! is constant during the epochs; the loss re-evaluates only the current parameters.

use super::ppoc_variant::{PpocBaseline, PpocVariant};
use super::stats::LossStats;
use candle_core::{DType, Tensor};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// One minibatch of B samples as candle tensors.
#[derive(Clone, Debug)]
pub struct Minibatch {
    /// Raw observations (B × raw_dim f32; a discrete observation as its index).
    pub obs: Tensor,
    /// Actions: u32 (B) for discrete, f32 (B × dim) for continuous.
    pub actions: Tensor,
    /// Forward option distribution ζ_t (B × n).
    pub zeta: Tensor,
    /// Behaviour α_t = Σ_{z,z'} ζ_t(z)·P_t[z,z'] (B).
    pub alpha: Tensor,
    /// Behaviour log π_θ_old(a_t | s_t, z) (B × n).
    pub log_pi_old: Tensor,
    /// Behaviour π_ψ_old(z' | s_t, a_t, z) (B × n × n).
    pub psi_old: Tensor,
    /// Value targets R_t[z] (B × n).
    pub returns: Tensor,
    /// Behaviour values V_old(s_t, z) (B × n), for diagnostics and value clipping by callers.
    pub values_old: Tensor,
    /// SOAP: GOA G (B × n, over z'); PPOEM: Q (B × n × n); PPO: A (B × 1).
    pub adv: Tensor,
    /// PPOEM posterior J_t[z,z'] (B × n × n); `None` for SOAP and PPO.
    pub joint: Option<Tensor>,
    /// PPOC (the authors' form) and DAC: the one-hot of z_{t−1}, all zeros where step t starts
    /// an episode (B × n); `None` for the other algorithms. (DAC's `adv` and `returns` are
    /// B × 2: low MDP, high MDP.)
    pub prev_option: Option<Tensor>,
}

impl Minibatch {
    /// Number of samples B.
    pub fn len(&self) -> Result<usize, LossError> {
        Ok(self.obs.dim(0)?)
    }

    /// Whether the minibatch has no samples.
    pub fn is_empty(&self) -> Result<bool, LossError> {
        Ok(self.len()? == 0)
    }
}

/// Loss coefficients, SB3 names and defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossCoefs {
    /// PPO clip range ε (0.2).
    pub clip_coef: f64,
    /// Entropy bonus coefficient (0.0, SB3 default).
    pub ent_coef: f64,
    /// Value-loss coefficient (0.5).
    pub vf_coef: f64,
    /// Normalise the advantages over the minibatch (SB3 `normalize_advantage`, true).
    pub norm_adv: bool,
    /// Which PPOC `--algo ppoc` trains (`options.ppoc_variant`); read by no other loss.
    pub ppoc_variant: PpocVariant,
    /// The soap-rl PPOC variant's option-policy baseline (`options.ppoc_baseline`); read by no
    /// other loss.
    pub ppoc_baseline: PpocBaseline,
}

impl Default for LossCoefs {
    fn default() -> Self {
        Self {
            clip_coef: 0.2,
            ent_coef: 0.0,
            vf_coef: 0.5,
            norm_adv: true,
            ppoc_variant: PpocVariant::Authors,
            ppoc_baseline: PpocBaseline::State,
        }
    }
}

/// A loss to back-propagate plus the scalars CleanRL logs.
#[derive(Clone, Debug)]
pub struct LossOutput {
    /// `L_pi + vf_coef·L_v − ent_coef·H`, a scalar with gradient.
    pub loss: Tensor,
    /// The logged scalars of this minibatch.
    pub stats: LossStats<f32>,
}

/// Errors of the loss functions: minibatches are assembled from actor data, so shapes are
/// checked rather than trusted.
#[derive(Debug, Error)]
pub enum LossError {
    /// A minibatch field has the wrong shape for this model and algorithm.
    #[error("minibatch field {field} has shape {got:?}, expected {expected:?}")]
    Shape {
        /// Field name.
        field: &'static str,
        /// Shape the algorithm needs.
        expected: Vec<usize>,
        /// Shape received.
        got: Vec<usize>,
    },
    /// PPOEM needs the posterior `joint`.
    #[error("PPOEM minibatch without the posterior J (joint)")]
    MissingJoint,
    /// PPOC and DAC need the previous options `prev_option`.
    #[error("PPOC/DAC minibatch without the previous options z_{{t-1}} (prev_option)")]
    MissingPrevOption,
    /// The algorithm cannot run with this number of options (PPO needs n = 1).
    #[error("{algo} needs {needed}, the model has n_options = {n}")]
    Options {
        /// Algorithm name.
        algo: &'static str,
        /// What it needs.
        needed: &'static str,
        /// The model's number of options.
        n: usize,
    },
    /// The minibatch is empty.
    #[error("empty minibatch")]
    Empty,
    /// A candle operation failed.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

/// `t` checked against `dims` (a trailing 1 may be omitted) and cast to `dtype`.
pub(crate) fn field(t: &Tensor, name: &'static str, dims: &[usize], dtype: DType) -> Result<Tensor, LossError> {
    let got = t.dims();
    let squeezed_ok = dims.last() == Some(&1) && got == &dims[..dims.len() - 1];
    if got != dims && !squeezed_ok {
        return Err(LossError::Shape {
            field: name,
            expected: dims.to_vec(),
            got: got.to_vec(),
        });
    }
    Ok(t.reshape(dims)?.to_dtype(dtype)?)
}

/// The sample count of `mb`, rejecting empty minibatches.
pub(crate) fn batch_len(mb: &Minibatch) -> Result<usize, LossError> {
    let b = mb.len()?;
    if b == 0 {
        return Err(LossError::Empty);
    }
    Ok(b)
}

/// A scalar tensor as f32.
pub(crate) fn scalar(t: &Tensor) -> Result<f32, LossError> {
    Ok(t.to_dtype(DType::F64)?.to_scalar::<f64>()? as f32)
}

impl LossOutput {
    /// `L = L_pi + vf_coef·L_v − ent_coef·H` (ARCHITECTURE.md, "Losses") with its logged scalars; the
    /// per-sample `ratio` (and the exact `log_ratio` when known, PPO) give approx_kl and clipfrac
    /// at the clip range `c.clip_coef` ("Optimisation and logged figures"). Shared by every loss of the PPO family.
    pub(crate) fn combine(
        policy_loss: &Tensor,
        value_loss: &Tensor,
        entropy_mean: &Tensor,
        c: &LossCoefs,
        ratio: &Tensor,
        log_ratio: Option<&Tensor>,
    ) -> Result<Self, LossError> {
        let loss = policy_loss
            .add(&value_loss.affine(c.vf_coef, 0.0)?)?
            .sub(&entropy_mean.affine(c.ent_coef, 0.0)?)?;
        let (approx_kl, clipfrac) = ratio_stats(ratio, log_ratio, c.clip_coef)?;
        Ok(Self {
            loss,
            stats: LossStats {
                policy_loss: scalar(policy_loss)?,
                value_loss: scalar(value_loss)?,
                entropy: scalar(entropy_mean)?,
                approx_kl,
                clipfrac,
            },
        })
    }
}

/// PPO's clipped surrogate (eq. 2) `−mean min(A·r, A·clip(r, 1−ε, 1+ε))` with `r = exp(log_ratio)`,
/// and r (for the logged approx_kl and clipfrac); shared by PPO, PPOC and DAC's two MDPs.
pub(crate) fn clipped_surrogate(adv: &Tensor, log_ratio: &Tensor, eps: f64) -> candle_core::Result<(Tensor, Tensor)> {
    let ratio = log_ratio.exp()?;
    let surr = adv
        .mul(&ratio)?
        .minimum(&adv.mul(&ratio.clamp(1.0 - eps, 1.0 + eps)?)?)?;
    Ok((surr.mean_all()?.neg()?, ratio))
}

/// `(approx_kl, clipfrac)` from per-sample ratios `r` (any shape), without gradient;
/// `log_ratio`, when known exactly (PPO), replaces `log r`.
pub(crate) fn ratio_stats(ratio: &Tensor, log_ratio: Option<&Tensor>, clip_coef: f64) -> Result<(f32, f32), LossError> {
    let r = ratio.detach().to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?;
    let log_r = match log_ratio {
        Some(l) => l.detach().to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?,
        None => r.iter().map(|x| x.ln()).collect(),
    };
    let count = r.len().max(1) as f64;
    let approx_kl = r.iter().zip(&log_r).map(|(r, l)| (r - 1.0) - l).sum::<f64>() / count;
    let clipfrac = r.iter().filter(|r| (*r - 1.0).abs() > clip_coef).count() as f64 / count;
    Ok((approx_kl as f32, clipfrac as f32))
}
