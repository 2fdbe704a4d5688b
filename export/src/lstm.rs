//! `ppo-lstm`'s actor LSTM and its critic as operators (docs/comparison-algorithms.md, "The
//! LSTM network"): torch's LSTM cell, gates in torch's `i, f, g, o` order, written out with
//! matrix products so the checkpoint's tensors are used as they are.
use soap_common::model::lstm_cell::{LSTM_ACTOR, LSTM_CRITIC, LSTM_PARAMS};
use soap_common::model::lstm_policy::critic_linear;
use soap_common::model::named_tensor::read;
use soap_common::model::PolicySpec;

use crate::graph::{Attr, Graph};
use crate::layers::{linear, Params};
use crate::ExportError;

/// One step of the LSTMs.
pub struct LstmStep {
    /// The actor LSTM's new h (B × H), the policy trunk's input.
    pub actor: String,
    /// The critic's output (B × H), the value trunk's input.
    pub critic: String,
    /// The state after the step, `[h_pi, c_pi, h_vf, c_vf]` or `[h_pi, c_pi]` (B × state_dim).
    pub state: String,
}

/// Advances `state` (already reset where an episode starts) on the features `feat`.
pub fn step(g: &mut Graph, p: Params, feat: &str, state: &str, spec: &PolicySpec) -> Result<LstmStep, ExportError> {
    let (hid, inp) = (spec.lstm_hidden_size, spec.feature_dim());
    let (h, c) = (g.slice(state, 1, 0, hid), g.slice(state, 1, hid, 2 * hid));
    let (actor_h, actor_c) = cell(g, p, LSTM_ACTOR, feat, (&h, &c), (inp, hid))?;
    if spec.critic_lstm {
        let (h, c) = (g.slice(state, 1, 2 * hid, 3 * hid), g.slice(state, 1, 3 * hid, 4 * hid));
        let (critic_h, critic_c) = cell(g, p, LSTM_CRITIC, feat, (&h, &c), (inp, hid))?;
        let state = g.op(
            "Concat",
            &[&actor_h, &actor_c, &critic_h, &critic_c],
            vec![("axis", Attr::Int(1))],
        );
        Ok(LstmStep {
            actor: actor_h,
            critic: critic_h,
            state,
        })
    } else {
        let critic = linear(g, p, feat, &critic_linear(inp, hid))?;
        let state = g.op("Concat", &[&actor_h, &actor_c], vec![("axis", Attr::Int(1))]);
        Ok(LstmStep {
            actor: actor_h,
            critic,
            state,
        })
    }
}

/// `(h', c')` of the cell `prefix`: gates = x·W_ihᵀ + b_ih + h·W_hhᵀ + b_hh; c' = σ(f)·c +
/// σ(i)·tanh(g); h' = σ(o)·tanh(c').
fn cell(
    g: &mut Graph,
    p: Params,
    prefix: &str,
    x: &str,
    (h, c): (&str, &str),
    (inp, hid): (usize, usize),
) -> Result<(String, String), ExportError> {
    let name = |k: usize| format!("{prefix}.{}", LSTM_PARAMS[k]);
    let gates = 4 * hid;
    let w_ih = g.f32s(&[gates, inp], read(p, &name(0), &[gates, inp])?);
    let w_hh = g.f32s(&[gates, hid], read(p, &name(1), &[gates, hid])?);
    let b_ih = g.f32s(&[gates], read(p, &name(2), &[gates])?);
    let b_hh = g.f32s(&[gates], read(p, &name(3), &[gates])?);
    let from_x = g.op("Gemm", &[x, &w_ih, &b_ih], vec![("transB", Attr::Int(1))]);
    let from_h = g.op("Gemm", &[h, &w_hh, &b_hh], vec![("transB", Attr::Int(1))]);
    let pre = g.bin("Add", &from_x, &from_h);
    let sizes = g.ints(&[hid as i64; 4]);
    let parts = g.op_n("Split", &[&pre, &sizes], vec![("axis", Attr::Int(1))], 4);
    let i = g.op("Sigmoid", &[&parts[0]], vec![]);
    let f = g.op("Sigmoid", &[&parts[1]], vec![]);
    let gg = g.op("Tanh", &[&parts[2]], vec![]);
    let o = g.op("Sigmoid", &[&parts[3]], vec![]);
    let fc = g.bin("Mul", &f, c);
    let ig = g.bin("Mul", &i, &gg);
    let c_new = g.bin("Add", &fc, &ig);
    let tc = g.op("Tanh", &[&c_new], vec![]);
    let h_new = g.bin("Mul", &o, &tc);
    Ok((h_new, c_new))
}
