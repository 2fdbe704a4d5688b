//! One LSTM layer in candle, with PyTorch `nn.LSTM`'s parameters, gate order and default
//! initialisation (docs/comparison-algorithms.md, "The LSTM network"), stepped one time step at a time so the recurrent
//! loss can reset the state inside a sequence and back-propagate through time.
//!
//! With `x` the input, `(h, c)` the state and `σ` the logistic function:
//!
//! ```text
//! [i, f, g, o] = W_ih x + b_ih + W_hh h + b_hh          (4H, torch's gate order)
//! i, f, o      = σ(i), σ(f), σ(o);   g = tanh(g)
//! c'           = f ⊙ c + i ⊙ g
//! h'           = o ⊙ tanh(c')
//! ```
//!
//! Parameters are named as torch names them inside a module: `{prefix}.weight_ih_l0` (4H × in),
//! `{prefix}.weight_hh_l0` (4H × H), `{prefix}.bias_ih_l0`, `{prefix}.bias_hh_l0` (4H). torch
//! initialises every one of them `U(−1/√H, 1/√H)`; SB3's `ortho_init` does not reach the LSTMs
//! (sb3-contrib creates them after the orthogonal pass), so this init holds either way. Each
//! parameter draws from its own seeded stream ([`super::init::param_rng`]).

use candle_core::{Tensor, D};
use candle_nn::VarBuilder;

use super::init::{param_rng, torch_default_uniform, ParamFactory};

/// Prefix of the actor's LSTM (sb3-contrib `lstm_actor`).
pub const LSTM_ACTOR: &str = "lstm_actor";
/// Prefix of the critic's LSTM (sb3-contrib `lstm_critic`, `enable_critic_lstm=True`).
pub const LSTM_CRITIC: &str = "lstm_critic";
/// torch's parameter names of a one-layer LSTM, in the order (W_ih, W_hh, b_ih, b_hh).
pub const LSTM_PARAMS: [&str; 4] = ["weight_ih_l0", "weight_hh_l0", "bias_ih_l0", "bias_hh_l0"];

/// One LSTM layer: `in_dim → hidden`.
#[derive(Clone, Debug)]
pub struct LstmCell {
    hidden: usize,
    w_ih: Tensor,
    w_hh: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
}

impl LstmCell {
    /// Creates the four parameters under `vb` (e.g. `lstm_actor`), torch's default init.
    pub fn new(
        factory: &ParamFactory,
        vb: &VarBuilder,
        seed: u64,
        in_dim: usize,
        hidden: usize,
    ) -> candle_core::Result<Self> {
        let shapes: [Vec<usize>; 4] = [
            vec![4 * hidden, in_dim],
            vec![4 * hidden, hidden],
            vec![4 * hidden],
            vec![4 * hidden],
        ];
        let mut params = Vec::with_capacity(4);
        for (name, shape) in LSTM_PARAMS.iter().zip(shapes) {
            let full = format!("{}.{name}", vb.prefix());
            let mut rng = param_rng(seed, &full);
            let values = torch_default_uniform(shape.iter().product(), hidden, &mut rng);
            params.push(factory.set(vb, name, &shape, values)?);
        }
        let [w_ih, w_hh, b_ih, b_hh]: [Tensor; 4] = params
            .try_into()
            .map_err(|_| candle_core::Error::Msg("four LSTM parameters".into()))?;
        Ok(Self {
            hidden,
            w_ih,
            w_hh,
            b_ih,
            b_hh,
        })
    }

    /// Hidden size H.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// One step for a batch: `x` (B × in), `h`, `c` (B × H) → the next `(h, c)`.
    pub fn step(&self, x: &Tensor, h: &Tensor, c: &Tensor) -> candle_core::Result<(Tensor, Tensor)> {
        let hid = self.hidden;
        let gates = x
            .matmul(&self.w_ih.t()?)?
            .broadcast_add(&self.b_ih)?
            .add(&h.matmul(&self.w_hh.t()?)?.broadcast_add(&self.b_hh)?)?;
        let gate = |k: usize| gates.narrow(D::Minus1, k * hid, hid);
        let (i, f, g, o) = (
            sigmoid(&gate(0)?)?,
            sigmoid(&gate(1)?)?,
            gate(2)?.tanh()?,
            sigmoid(&gate(3)?)?,
        );
        let c_next = f.mul(c)?.add(&i.mul(&g)?)?;
        let h_next = o.mul(&c_next.tanh()?)?;
        Ok((h_next, c_next))
    }
}

/// σ(x) = ½(1 + tanh(x/2)), through candle ops that all have gradients.
fn sigmoid(x: &Tensor) -> candle_core::Result<Tensor> {
    x.affine(0.5, 0.0)?.tanh()?.affine(0.5, 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    /// The step equals the textbook LSTM equations evaluated in plain f64 from the stored
    /// parameters, and the init lies in torch's U(−1/√H, 1/√H).
    #[test]
    fn step_matches_the_lstm_equations() -> candle_core::Result<()> {
        let (in_dim, hid) = (3, 2);
        let varmap = VarMap::new();
        let factory = ParamFactory::new(&varmap, 7, DType::F64, &Device::Cpu);
        let cell = LstmCell::new(&factory, &factory.var_builder().pp(LSTM_ACTOR), 7, in_dim, hid)?;
        let get = |n: &str| -> Vec<f64> {
            let data = varmap.data().lock().unwrap();
            data[&format!("{LSTM_ACTOR}.{n}")]
                .as_tensor()
                .flatten_all()
                .unwrap()
                .to_vec1()
                .unwrap()
        };
        let (w_ih, w_hh, b_ih, b_hh) = (
            get(LSTM_PARAMS[0]),
            get(LSTM_PARAMS[1]),
            get(LSTM_PARAMS[2]),
            get(LSTM_PARAMS[3]),
        );
        let bound = 1.0 / (hid as f64).sqrt();
        assert!(w_ih
            .iter()
            .chain(&w_hh)
            .chain(&b_ih)
            .chain(&b_hh)
            .all(|v| v.abs() < bound));
        let (x, h, c) = ([0.3, -1.2, 0.7], [0.1, -0.4], [0.5, -0.2]);
        let t = |v: &[f64]| Tensor::from_slice(v, (1, v.len()), &Device::Cpu);
        let (h1, c1) = cell.step(&t(&x)?, &t(&h)?, &t(&c)?)?;
        let (h1, c1) = (h1.flatten_all()?.to_vec1::<f64>()?, c1.flatten_all()?.to_vec1::<f64>()?);
        let sig = |v: f64| 1.0 / (1.0 + (-v).exp());
        for k in 0..hid {
            let pre = |gate: usize| {
                let row = gate * hid + k;
                b_ih[row]
                    + b_hh[row]
                    + (0..in_dim).map(|j| w_ih[row * in_dim + j] * x[j]).sum::<f64>()
                    + (0..hid).map(|j| w_hh[row * hid + j] * h[j]).sum::<f64>()
            };
            let c_want = sig(pre(1)) * c[k] + sig(pre(0)) * pre(2).tanh();
            let h_want = sig(pre(3)) * c_want.tanh();
            assert!((c1[k] - c_want).abs() < 1e-12 && (h1[k] - h_want).abs() < 1e-12);
        }
        Ok(())
    }
}
