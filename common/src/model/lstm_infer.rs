//! The plain-f32 mirror of `ppo-lstm`'s actor LSTM and its critic's LSTM or linear layer
//! (docs/comparison-algorithms.md, "The LSTM network"), for acting: the same equations as [`super::lstm_cell`] as
//! loops over
//! slices, read from the same named tensors (`lstm_actor.weight_ih_l0`, ...), so weights travel
//! to actors unchanged.
//!
//! The weights are stored transposed (`in × 4H`, `H × 4H`) so each input adds one contiguous
//! row to the gate pre-activations, and a zero input (one-hot features) is skipped.

use candle_core::Tensor;

use super::lstm_cell::{LSTM_ACTOR, LSTM_CRITIC, LSTM_PARAMS};
use super::lstm_policy::critic_linear;
use super::named_tensor::read;
use super::spec::ModelError;
use crate::layers::{ActingParams, Linear};

/// One LSTM layer in f32.
#[derive(Clone, Debug)]
pub(crate) struct LstmF32 {
    hidden: usize,
    /// `in_dim × 4H`: row `i` is column `i` of W_ih.
    w_ih_t: Vec<f32>,
    /// `H × 4H`: row `j` is column `j` of W_hh.
    w_hh_t: Vec<f32>,
    /// b_ih + b_hh.
    bias: Vec<f32>,
}

impl LstmF32 {
    fn load(
        get: &dyn Fn(&str) -> Option<Tensor>,
        prefix: &str,
        in_dim: usize,
        hidden: usize,
    ) -> Result<Self, ModelError> {
        let name = |k: usize| format!("{prefix}.{}", LSTM_PARAMS[k]);
        let gates = 4 * hidden;
        let w_ih = read(get, &name(0), &[gates, in_dim])?;
        let w_hh = read(get, &name(1), &[gates, hidden])?;
        let b_ih = read(get, &name(2), &[gates])?;
        let b_hh = read(get, &name(3), &[gates])?;
        let transpose = |w: &[f32], cols: usize| {
            let mut t = vec![0.0; w.len()];
            for r in 0..gates {
                for k in 0..cols {
                    t[k * gates + r] = w[r * cols + k];
                }
            }
            t
        };
        Ok(Self {
            hidden,
            w_ih_t: transpose(&w_ih, in_dim),
            w_hh_t: transpose(&w_hh, hidden),
            bias: b_ih.iter().zip(&b_hh).map(|(a, b)| a + b).collect(),
        })
    }

    /// One step: `(h, c)` (each H) ← LSTM(x, (h, c)); `gates` is scratch.
    fn step(&self, x: &[f32], h: &mut [f32], c: &mut [f32], gates: &mut Vec<f32>) {
        let hid = self.hidden;
        let width = 4 * hid;
        gates.clear();
        gates.extend_from_slice(&self.bias);
        let rows = x
            .iter()
            .zip(self.w_ih_t.chunks_exact(width))
            .chain(h.iter().zip(self.w_hh_t.chunks_exact(width)));
        for (&v, row) in rows {
            if v != 0.0 {
                gates.iter_mut().zip(row).for_each(|(g, w)| *g += v * w);
            }
        }
        let sigmoid = |v: f32| 1.0 / (1.0 + (-v).exp());
        for k in 0..hid {
            let (i, f) = (sigmoid(gates[k]), sigmoid(gates[hid + k]));
            let (g, o) = (gates[2 * hid + k].tanh(), sigmoid(gates[3 * hid + k]));
            c[k] = f * c[k] + i * g;
            h[k] = o * c[k].tanh();
        }
    }
}

/// The critic's part in f32: its LSTM or its linear layer.
#[derive(Clone, Debug)]
enum CriticF32 {
    Lstm(LstmF32),
    Linear(Linear),
}

/// The actor LSTM and the critic, stepped on one env's state `[h_pi, c_pi, h_vf, c_vf]`
/// (`[h_pi, c_pi]` when the critic has no LSTM).
#[derive(Clone, Debug)]
pub(crate) struct LstmPairF32 {
    actor: LstmF32,
    critic: CriticF32,
}

impl LstmPairF32 {
    /// Reads the actor LSTM and the critic's LSTM (`critic_lstm`) or linear layer
    /// (`feature_dim → hidden`, into `params`) by checkpoint key.
    pub(crate) fn load(
        get: &dyn Fn(&str) -> Option<Tensor>,
        params: &mut ActingParams,
        feature_dim: usize,
        hidden: usize,
        critic_lstm: bool,
    ) -> Result<Self, ModelError> {
        let critic = match critic_lstm {
            true => CriticF32::Lstm(LstmF32::load(get, LSTM_CRITIC, feature_dim, hidden)?),
            false => CriticF32::Linear(params.linear(get, &critic_linear(feature_dim, hidden))?),
        };
        Ok(Self {
            actor: LstmF32::load(get, LSTM_ACTOR, feature_dim, hidden)?,
            critic,
        })
    }

    /// Advances the actor's `(h, c)` (the first 2H floats of `state`) on features `x`; its new
    /// h is the policy trunk's input.
    pub(crate) fn step_actor(&self, x: &[f32], state: &mut [f32], gates: &mut Vec<f32>) {
        let hid = self.actor.hidden;
        let (h, c) = state[..2 * hid].split_at_mut(hid);
        self.actor.step(x, h, c, gates);
    }

    /// The critic's output on features `x`, the value trunk's input, into `latent` (H): the new
    /// h of its LSTM, whose `(h, c)` (floats 2H..4H of `state`) it advances, or its linear layer
    /// (read from `params`).
    pub(crate) fn step_critic(
        &self,
        params: &ActingParams,
        x: &[f32],
        state: &mut [f32],
        gates: &mut Vec<f32>,
        latent: &mut Vec<f32>,
    ) {
        let hid = self.actor.hidden;
        latent.resize(hid, 0.0);
        match &self.critic {
            CriticF32::Lstm(cell) => {
                let (h, c) = state[2 * hid..4 * hid].split_at_mut(hid);
                cell.step(x, h, c, gates);
                latent.copy_from_slice(h);
            }
            CriticF32::Linear(layer) => layer.forward_sample(params, x, latent),
        }
    }
}
