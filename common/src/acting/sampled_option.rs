//! Acting with a sampled, committed option (PPOC and DAC; docs/comparison-algorithms.md, "Acting with a sampled
//! option"), next to the
//! belief mode of SOAP/PPOEM: the collector's ζ of an env holds the one-hot of its option, or
//! the uniform 1/n it is reset to after a done step, which marks an episode start (with n = 1
//! the two coincide and nothing depends on the difference).
//!
//! Per step t of an env, with `H_t` the option transition of [`option_transition`] at s_t:
//! - PPOC and DAC (the authors' final `ppoc/` and `dac/`): z_t ~ H_t[z_{t−1}, ·] (every row is
//!   π_Ω(·|s_t) at a start: "terminate z_{t−1} with probability β(s_t, z_{t−1}), then
//!   z ~ π_Ω(·|s_t)" in one draw); act with z_t; record Ψ_t = H_t. The bootstrap values are the
//!   arrival values U(s', z) = Σ_z' H'[z, z']·V(s', z') (see [`bootstrap`]).
//! - The soap-rl PPOC variant ([`OptionCritic::PpocSharedBeta`]): at an episode start
//!   z_t ~ π_Ω(·|s_t); act with z_t; record Ψ_t = H_t, then z_{t+1} ~ H_t[z_t, ·] with the one
//!   β(s_t); the start step does not force a second switch.
//!
//! Every draw uses the env's own sampling RNG, so slices of a run's envs act as the whole.
//! [`SampledOption`] is this mode as the collector's acting memory.
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::memory::{Acted, ActingMemory, Zetas};
use super::sampling::sample_index;
use crate::model::option_critic::option_transition;
use crate::model::{ActOut, InferenceNet, ModelError, OptionCritic};
use crate::trajectory::Rollout;

/// The option a ζ commits to: `Some(z)` for a one-hot ζ, `None` for an episode start.
pub fn committed(zeta: &[f32]) -> Option<usize> {
    let z = zeta.iter().position(|&p| p == 1.0)?;
    zeta.iter().enumerate().all(|(k, &p)| k == z || p == 0.0).then_some(z)
}

/// Writes the one-hot of `z` into `zeta`.
pub fn set_one_hot(zeta: &mut [f32], z: usize) {
    zeta.fill(0.0);
    zeta[z] = 1.0;
}

/// Env `j`'s option transition H (n × n) from the outputs of the last `act_step`.
pub fn transition_of(act: &ActOut, n: usize, j: usize, start: bool, out: &mut [f32]) {
    let w = act.beta.len() / act.batch.max(1);
    option_transition(
        &act.omega[j * n..(j + 1) * n],
        &act.beta[j * w..(j + 1) * w],
        start,
        out,
    );
}

/// Before env `j` acts at step t: the option it acts with, written into `zeta` as a one-hot,
/// and H_t into `psi`; `pick` draws an index from a distribution (a sample while training, the
/// mode in deterministic evaluation).
pub fn choose_option(
    kind: OptionCritic,
    act: &ActOut,
    j: usize,
    zeta: &mut [f32],
    pick: &mut impl FnMut(&[f32]) -> usize,
    psi: &mut [f32],
) {
    let n = zeta.len();
    let prev = committed(zeta);
    let start = prev.is_none();
    if kind.draws_before_acting() {
        // A start switches for sure (every row π_Ω), so row 0 serves there.
        transition_of(act, n, j, start, psi);
        let row = prev.unwrap_or(0);
        let z = pick(&psi[row * n..(row + 1) * n]);
        set_one_hot(zeta, z);
    } else {
        // The variant decided z_t at the previous step; only an episode start draws from π_Ω
        // here, and z_t persists into t+1 unless β(s_t) terminates it.
        transition_of(act, n, j, false, psi);
        if start {
            let z = pick(&act.omega[j * n..(j + 1) * n]);
            set_one_hot(zeta, z);
        }
    }
}

/// After acting with the option in `zeta`: the soap-rl PPOC variant draws z_{t+1} from
/// H_t[z_t, ·] (`psi` is H_t); PPOC and DAC keep z_t, which is the next step's z_{t−1}.
pub fn advance_option(kind: OptionCritic, zeta: &mut [f32], psi: &[f32], pick: &mut impl FnMut(&[f32]) -> usize) {
    if !kind.draws_before_acting() {
        let n = zeta.len();
        let z = committed(zeta).unwrap_or(0);
        let next = pick(&psi[z * n..(z + 1) * n]);
        set_one_hot(zeta, next);
    }
}

/// `pick` for training: an index drawn with the env's sampling RNG.
pub fn sampler(rng: &mut ChaCha8Rng) -> impl FnMut(&[f32]) -> usize + '_ {
    move |w| sample_index(w, rng.random::<f64>())
}

/// The bootstrap values Vnext[z] of env `j` from the last `act_step` (at s_{t+1}, the final
/// observation of a truncated episode, or s_T): V(s', z) except for PPOC and DAC, whose
/// learners read the arrival value `U(s', z) = Σ_z' H'[z, z']·V(s', z')` with H' at s'.
/// `truncated` marks the final observation of a truncated episode, where DAC's H' switches
/// for sure (every row π_Ω(·|s'), as the authors pass the done flags as episode starts) and
/// PPOC's goes through β(s', z) (theirs passes none). `h` is scratch.
pub fn bootstrap(
    kind: Option<OptionCritic>,
    act: &ActOut,
    j: usize,
    truncated: bool,
    h: &mut Vec<f32>,
    out: &mut [f32],
) {
    let n = out.len();
    if let Some(kind) = kind.filter(|k| k.draws_before_acting()) {
        h.resize(n * n, 0.0);
        transition_of(act, n, j, truncated && kind.forced_switch_after_truncation(), h);
    }
    bootstrap_with(kind, &act.values[j * n..(j + 1) * n], h, out);
}

/// [`bootstrap`] from the values V(s', ·) and, for PPOC and DAC, an H' at s' already computed
/// (inside a rollout that is the H_{t+1} [`choose_option`] wrote for the next step, so the
/// actor does not evaluate it twice); `h` is not read for the other algorithms.
pub fn bootstrap_with(kind: Option<OptionCritic>, values: &[f32], h: &[f32], out: &mut [f32]) {
    if !kind.is_some_and(|k| k.draws_before_acting()) {
        out.copy_from_slice(values);
        return;
    }
    let n = out.len();
    for (u, row) in out.iter_mut().zip(h.chunks_exact(n)) {
        *u = row.iter().zip(values).map(|(p, v)| p * v).sum();
    }
}

/// PPOC's and DAC's acting memory: per env the committed option as a one-hot ζ (1/n at an
/// episode start), with the option transitions H_t chosen with at the current step.
pub(super) struct SampledOption<'a> {
    policy: &'a InferenceNet,
    kind: OptionCritic,
    zeta: Zetas,
    /// H_t of every env (E×n×n).
    h: Vec<f32>,
    /// H' of a bootstrap observation.
    bootstrap_h: Vec<f32>,
}

impl<'a> SampledOption<'a> {
    /// The options `zeta` of the envs acting with `policy`, whose heads are of `kind`.
    pub(super) fn new(policy: &'a InferenceNet, kind: OptionCritic, zeta: Zetas) -> Self {
        SampledOption {
            policy,
            kind,
            zeta,
            h: Vec::new(),
            bootstrap_h: Vec::new(),
        }
    }
}

impl ActingMemory for SampledOption<'_> {
    /// Those that draw before acting ship z_{−1} per env (zeros at an episode start).
    fn record_start(&self, state0: &mut Vec<f32>) {
        if self.kind.draws_before_acting() {
            for zeta in self.zeta.rows() {
                let prev = committed(zeta);
                state0.extend((0..zeta.len()).map(|z| if prev == Some(z) { 1.0 } else { 0.0 }));
            }
        }
    }

    fn reset(&mut self, e: usize) {
        self.zeta.reset(e);
    }

    fn act(&mut self, obs: &[f32], out: &mut ActOut, rngs: &mut [ChaCha8Rng]) -> Result<(), ModelError> {
        self.policy.act_step(obs, out)?;
        let nn = self.zeta.n() * self.zeta.n();
        self.h.resize(self.zeta.n_envs() * nn, 0.0);
        for (e, rng) in rngs.iter_mut().enumerate().take(self.zeta.n_envs()) {
            let h = &mut self.h[e * nn..(e + 1) * nn];
            choose_option(self.kind, out, e, self.zeta.row_mut(e), &mut sampler(rng), h);
        }
        Ok(())
    }

    /// The H_t just chosen with is the arrival transition at s_t.
    fn arrival(&self, e: usize, values: &[f32], dst: &mut [f32]) {
        let nn = self.zeta.n() * self.zeta.n();
        bootstrap_with(Some(self.kind), values, &self.h[e * nn..(e + 1) * nn], dst);
    }

    fn zeta(&self, e: usize) -> &[f32] {
        self.zeta.row(e)
    }

    fn advance(&mut self, acted: Acted<'_>, rollout: &mut Rollout, t: usize) -> Result<(), ModelError> {
        let nn = self.zeta.n() * self.zeta.n();
        for (e, rng) in acted.rngs.iter_mut().enumerate().take(self.zeta.n_envs()) {
            let i = rollout.index(e, t);
            let h = &self.h[e * nn..(e + 1) * nn];
            rollout.psi[i * nn..(i + 1) * nn].copy_from_slice(h);
            advance_option(self.kind, self.zeta.row_mut(e), h, &mut sampler(rng));
        }
        Ok(())
    }

    fn values(&mut self, obs: &[f32], _truncated: Option<&[bool]>, out: &mut ActOut) -> Result<(), ModelError> {
        self.policy.act_step(obs, out)
    }

    fn bootstrap(&mut self, out: &ActOut, j: usize, truncated: bool, dst: &mut [f32]) {
        bootstrap(Some(self.kind), out, j, truncated, &mut self.bootstrap_h, dst);
    }

    fn into_state(self: Box<Self>) -> (Vec<f32>, Vec<f32>) {
        (self.zeta.into_vec(), Vec::new())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn committed_reads_one_hots_only() {
        assert_eq!(committed(&[0.0, 1.0, 0.0]), Some(1));
        assert_eq!(committed(&[1.0 / 3.0; 3]), None);
        assert_eq!(committed(&[1.0]), Some(0));
        assert_eq!(committed(&[1.0, 1.0]), None);
    }
}
