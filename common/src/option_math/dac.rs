//! DAC's backward pass (Zhang & Whiteson 2019; docs/comparison-algorithms.md, "The option-critic backward pass"): GAE
//! in the low MDP
//! (state (s_t, z_t), action a_t) and in the high MDP (state (s_t, z_{t−1}), action z_t), on the
//! same stream, as the authors' `dac/buffers.py` computes them.
//!
//! With z_t the recorded option (ζ_t one-hot), `prev_t` = z_{t−1} (none at an episode start),
//! H_t = Ψ_t the behaviour option transition (row z_{t−1} is π_H(·|s_t, z_{t−1}); every row is
//! π_Ω(·|s_t) at a start) and Vnext_t[z] = U(s_{t+1}, z) = Σ_z' H_{t+1}[z, z']·V(s_{t+1}, z') the
//! arrival value the actor recorded (0 when terminated):
//!
//! ```text
//! low:   V_t  = V(s_t, z_t)
//!        V'_t = V(s_{t+1}, z_{t+1})  inside the chunk and not done,  else Vnext_t[z_t]
//! high:  VH_t = Σ_z' H_t[prev_t, z']·V(s_t, z')                     (= U(s_t, z_{t−1}))
//!        VH'_t = Vnext_t[z_t]                                        (= U(s_{t+1}, z_t))
//! both:  δ_t = r_t + γ·next_t − cur_t,  A_t = δ_t + γλ·(1 − done_t)·A_{t+1}  (A_T = 0),
//!        R_t = A_t + cur_t
//! ```
//!
//! The authors take V'_t at a done step or the chunk end from a fresh sample z ~ π_H(·|s', z_t)
//! that nobody acts with; its expectation U(s', z_t) is used here instead (lower variance, same
//! mean). Inside the chunk V'_t is exactly theirs: the value of the option actually taken next.
use num_traits::Float;

use super::stream::{assert_len, StreamInputs};

/// The option a one-hot row commits to (the largest entry; 0 for an all-zero row).
pub fn option_of<F: Float>(row: &[F]) -> usize {
    row.iter()
        .enumerate()
        .fold(0, |best, (i, &v)| if v > row[best] { i } else { best })
}

/// Writes `prev` (T×n): the one-hot of z_{t−1} for every step, all zeros where step t starts
/// an episode. `state0` (n) is the stream's z_{−1} as the actor shipped it (zeros: a start).
pub fn previous_options<F: Float>(inp: &StreamInputs<F>, state0: &[F], prev: &mut [F]) {
    let (n, t_len) = (inp.n, inp.len());
    assert_len("state0", "n", n, state0.len());
    assert_len("prev", "T×n", t_len * n, prev.len());
    for t in 0..t_len {
        let row = &mut prev[t * n..(t + 1) * n];
        if t == 0 {
            row.copy_from_slice(state0);
        } else if inp.done[t - 1] {
            row.iter_mut().for_each(|p| *p = F::zero());
        } else {
            let z = option_of(&inp.zeta[(t - 1) * n..t * n]);
            row.iter_mut()
                .enumerate()
                .for_each(|(k, p)| *p = if k == z { F::one() } else { F::zero() });
        }
    }
}

/// Low- and high-MDP advantages and value targets of one stream. `prev` comes from
/// [`previous_options`]; `low` and `high` are T×2 (`[A_t, R_t]` per step).
pub fn dac_gae<F: Float>(inp: &StreamInputs<F>, prev: &[F], low: &mut [F], high: &mut [F]) {
    inp.assert_valid();
    let (n, t_len) = (inp.n, inp.len());
    assert_len("prev", "T×n", t_len * n, prev.len());
    assert_len("low", "T×2", t_len * 2, low.len());
    assert_len("high", "T×2", t_len * 2, high.len());
    let (gamma, gamma_lambda) = (inp.gamma, inp.gamma * inp.gae_lambda);
    let (mut a_low, mut a_high) = (F::zero(), F::zero());
    for t in (0..t_len).rev() {
        let z = option_of(&inp.zeta[t * n..(t + 1) * n]);
        let values = &inp.value[t * n..(t + 1) * n];
        let inside = t + 1 < t_len && !inp.done[t];
        let v_low = values[z];
        let next_low = match inside {
            true => inp.value[(t + 1) * n + option_of(&inp.zeta[(t + 1) * n..(t + 2) * n])],
            false => inp.value_next[t * n + z],
        };
        let p = &prev[t * n..(t + 1) * n];
        // At an episode start every row of H_t is π_Ω(·|s_t), so row 0 serves.
        let row = if p.iter().all(|&x| x == F::zero()) {
            0
        } else {
            option_of(p)
        };
        let h = &inp.psi[(t * n + row) * n..(t * n + row + 1) * n];
        let v_high = h.iter().zip(values).fold(F::zero(), |acc, (&w, &v)| acc + w * v);
        let next_high = inp.value_next[t * n + z];
        // (1 − done_t)·A_{t+1} by a branch, so nothing of the next episode leaks back.
        let (carry_low, carry_high) = match inside {
            true => (gamma_lambda * a_low, gamma_lambda * a_high),
            false => (F::zero(), F::zero()),
        };
        let r = inp.reward[t];
        a_low = r + gamma * next_low - v_low + carry_low;
        a_high = r + gamma * next_high - v_high + carry_high;
        low[2 * t] = a_low;
        low[2 * t + 1] = a_low + v_low;
        high[2 * t] = a_high;
        high[2 * t + 1] = a_high + v_high;
    }
}
