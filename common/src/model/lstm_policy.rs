//! The recurrent part of `ppo-lstm` in candle (docs/comparison-algorithms.md, "The LSTM network"): sb3-contrib's
//! `RecurrentActorCriticPolicy`, one LSTM for the actor and, with `enable_critic_lstm=True`, a
//! separate one for the critic, both on the same features. Their outputs replace the features
//! as the input of the policy and value trunks of [`super::OptionPolicy`] (one option, no
//! transition model): `features → lstm_actor → pi trunk → action head` and
//! `features → lstm_critic → vf trunk → value head`. With `enable_critic_lstm=False` the
//! critic is sb3-contrib's `critic = nn.Linear(features, H)` (PyTorch's default init, no
//! nonlinearity after it): `features → critic → vf trunk → value head`, with no state.
//!
//! Training unrolls both LSTMs over padded sequences (S sequences × L steps, sequence-major),
//! each from its stored state, with the state multiplied by `1 − episode_start` before every
//! step as sb3-contrib's `_process_sequence` does, so gradients flow back through time inside
//! a sequence but never across an episode start.
//!
//! Recurrent state layout per env (`state_dim = 4H` floats): `[h_pi, c_pi, h_vf, c_vf]`; without
//! the critic LSTM `[h_pi, c_pi]` (2H).

use candle_core::{Module, Tensor, D};
use candle_nn::{Linear, VarBuilder};

use super::init::{ParamFactory, UNIT_GAIN};
use super::layout::LinearLayer;
use super::lstm_cell::{LstmCell, LSTM_ACTOR, LSTM_CRITIC};

/// Prefix of the critic's linear layer when it has no LSTM (sb3-contrib `critic`).
pub const CRITIC_LINEAR: &str = "critic";

/// The critic's linear layer `feature_dim → hidden` of a net without a critic LSTM (PyTorch's
/// default init, so the gain is unused).
pub fn critic_linear(feature_dim: usize, hidden: usize) -> LinearLayer {
    LinearLayer::new(CRITIC_LINEAR.to_string(), feature_dim, hidden, UNIT_GAIN)
}

/// What the critic puts between the features and the value trunk.
#[derive(Clone, Debug)]
pub enum Critic {
    /// Its own LSTM (`lstm_critic`, `enable_critic_lstm=True`).
    Lstm(LstmCell),
    /// A linear layer `features → H` (`critic`, `enable_critic_lstm=False`).
    Linear(Linear),
}

/// The actor LSTM and the critic's recurrent or linear part.
#[derive(Clone, Debug)]
pub struct RecurrentLstms {
    /// `lstm_actor`.
    pub actor: LstmCell,
    /// `lstm_critic`, or the `critic` layer.
    pub critic: Critic,
}

impl RecurrentLstms {
    /// The actor LSTM `feature_dim → hidden` under `root` (`lstm_actor.*`) and the critic's
    /// LSTM (`lstm_critic.*`) when `critic_lstm`, else its linear layer (`critic.*`, PyTorch's
    /// default init: sb3-contrib creates it after the orthogonal pass).
    pub fn new(
        factory: &ParamFactory,
        root: &VarBuilder,
        seed: u64,
        feature_dim: usize,
        hidden: usize,
        critic_lstm: bool,
    ) -> candle_core::Result<Self> {
        let critic = if critic_lstm {
            Critic::Lstm(LstmCell::new(
                factory,
                &root.pp(LSTM_CRITIC),
                seed,
                feature_dim,
                hidden,
            )?)
        } else {
            let torch_init = factory.clone().with_ortho_init(false);
            Critic::Linear(torch_init.linear_layer(&critic_linear(feature_dim, hidden))?)
        };
        Ok(Self {
            actor: LstmCell::new(factory, &root.pp(LSTM_ACTOR), seed, feature_dim, hidden)?,
            critic,
        })
    }

    /// Hidden size H.
    pub fn hidden(&self) -> usize {
        self.actor.hidden()
    }

    /// The actor and critic outputs (each `S·L × H`, sequence-major like `feats`) for features
    /// `feats` (`S·L × F`), reset flags `episode_start` (`S × L`, 1 where the state is zeroed
    /// before that step) and start states `state0` (`S × state_dim`, the layout above).
    pub fn latents(
        &self,
        feats: &Tensor,
        episode_start: &Tensor,
        state0: &Tensor,
    ) -> candle_core::Result<(Tensor, Tensor)> {
        let (n_seq, max_len) = episode_start.dims2()?;
        let hid = self.hidden();
        let part = |k: usize| state0.narrow(D::Minus1, k * hid, hid);
        let feats = feats.reshape((n_seq, max_len, feats.dim(D::Minus1)?))?;
        // keep_t = 1 − episode_start_t, as a column to scale each sequence's state.
        let keep = episode_start.affine(-1.0, 1.0)?;
        let pi = unroll(&self.actor, &feats, &keep, part(0)?, part(1)?)?;
        let vf = match &self.critic {
            Critic::Lstm(cell) => unroll(cell, &feats, &keep, part(2)?, part(3)?)?,
            Critic::Linear(layer) => layer.forward(&feats.reshape((n_seq * max_len, ()))?)?,
        };
        Ok((pi, vf))
    }
}

/// Runs `cell` over `feats` (S × L × F) from `(h, c)`, zeroing the state where `keep` (S × L)
/// is 0; returns the outputs h_t as `S·L × H`.
fn unroll(cell: &LstmCell, feats: &Tensor, keep: &Tensor, mut h: Tensor, mut c: Tensor) -> candle_core::Result<Tensor> {
    let (n_seq, max_len, _) = feats.dims3()?;
    let mut outs = Vec::with_capacity(max_len);
    for t in 0..max_len {
        let k = keep.narrow(1, t, 1)?;
        let x = feats.narrow(1, t, 1)?.squeeze(1)?;
        (h, c) = cell.step(&x, &h.broadcast_mul(&k)?, &c.broadcast_mul(&k)?)?;
        outs.push(h.unsqueeze(1)?);
    }
    Tensor::cat(&outs, 1)?.reshape((n_seq * max_len, cell.hidden()))
}
