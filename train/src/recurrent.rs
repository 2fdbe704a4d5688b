//! `ppo-lstm`'s minibatches (docs/comparison-algorithms.md, "Training through time"): sb3-contrib RecurrentPPO's
//! sampler over
//! one rollout, turned into padded sequences with the LSTM state each one starts from.
//!
//! - **Order.** Each epoch takes the flat env-major step indices `0..E·T` rotated at a random
//!   split point (`[k, …, E·T−1, 0, …, k−1]`) and cuts them into contiguous minibatches of
//!   `batch_size` steps ([`rotate`]); the order inside an env stream is kept.
//! - **Sequences.** Inside a minibatch a new sequence starts at its first step, at every env's
//!   first step (an env boundary) and after every done step (an episode start). Sequences are
//!   padded to the longest one; the loss keeps only the real rows.
//! - **Start states.** sb3-contrib stores the LSTM state of every step while acting. Chunks
//!   carry only each stream's `state0`, so [`Sequences::prepare`] replays every stream once per
//!   update, through the same f32 mirror the actors act with and the weights of the update's
//!   start, resetting at each episode start; in sync and in-process runs those are the weights
//!   that acted, so the replayed states are the actors' own. Async chunks (policy lag) get the
//!   states of the newer weights.
//! - **BPTT.** The loss unrolls the candle LSTMs through each sequence from its start state
//!   ([`soap_common::model::lstm_policy`]).
use anyhow::{Context, Result};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use soap_common::algo::ppo_lstm::SequenceBatch;
use soap_common::candle_core::Tensor;
use soap_common::loss::Minibatch;
use soap_common::model::ActOut;
use soap_common::trajectory::Rollout;

use crate::agent::Agent;

/// The replayed LSTM states of one rollout and the buffers of its sequence batches.
#[derive(Default)]
pub struct Sequences {
    /// The state fed into each step (E·T × state_dim, env-major), already reset at episode starts.
    states: Vec<f32>,
    state_dim: usize,
    act: ActOut,
}

impl Sequences {
    /// Replays every env stream of `rollout` from its `state0` with `agent`'s current weights
    /// and records the state fed into each step.
    pub fn prepare(&mut self, agent: &Agent, rollout: &Rollout) -> Result<()> {
        let net = agent.inference()?;
        let s = rollout.shape;
        let d = agent.spec.state_dim();
        anyhow::ensure!(
            s.state_dim == d && rollout.state0.len() == s.n_envs * d,
            "ppo-lstm rollout without its LSTM states (state_dim {}, {} state0 values for {} envs × {d})",
            s.state_dim,
            rollout.state0.len(),
            s.n_envs
        );
        self.state_dim = d;
        self.states.resize(s.len() * d, 0.0);
        let mut state = rollout.state0.clone();
        let mut obs = vec![0.0f32; s.n_envs * s.obs_dim];
        for t in 0..s.n_steps {
            for e in 0..s.n_envs {
                let i = rollout.index(e, t);
                let st = &mut state[e * d..(e + 1) * d];
                if t > 0 && rollout.done[i - 1] {
                    st.fill(0.0);
                }
                self.states[i * d..(i + 1) * d].copy_from_slice(st);
                obs[e * s.obs_dim..(e + 1) * s.obs_dim]
                    .copy_from_slice(&rollout.obs[i * s.obs_dim..(i + 1) * s.obs_dim]);
            }
            net.act_recurrent(&obs, &mut state, &mut self.act)
                .context("replaying the LSTM states")?;
        }
        Ok(())
    }

    /// The sequences of the minibatch `idx` (consecutive flat step indices, wrapping from the
    /// last step to the first), whose per-step quantities in `idx` order are `steps`.
    pub fn batch(&self, rollout: &Rollout, idx: &[usize], steps: Minibatch) -> Result<SequenceBatch> {
        let s = rollout.shape;
        let (t_len, d, raw) = (s.n_steps, self.state_dim, s.obs_dim);
        // A sequence starts at the minibatch's first step, at an env's first step and after a done.
        let starts: Vec<usize> = (0..idx.len())
            .filter(|&k| k == 0 || idx[k].is_multiple_of(t_len) || rollout.done[idx[k] - 1])
            .collect();
        let ends: Vec<usize> = starts[1..].iter().copied().chain([idx.len()]).collect();
        let n_seq = starts.len();
        let max_len = starts.iter().zip(&ends).map(|(a, b)| b - a).max().unwrap_or(0);
        let mut obs = vec![0.0f32; n_seq * max_len * raw];
        let mut episode_start = vec![0.0f32; n_seq * max_len];
        let mut state0 = Vec::with_capacity(n_seq * d);
        let mut valid = Vec::with_capacity(idx.len());
        for (q, (&a, &b)) in starts.iter().zip(&ends).enumerate() {
            let first = idx[a];
            state0.extend_from_slice(&self.states[first * d..(first + 1) * d]);
            for (j, &i) in idx[a..b].iter().enumerate() {
                let row = q * max_len + j;
                obs[row * raw..(row + 1) * raw].copy_from_slice(&rollout.obs[i * raw..(i + 1) * raw]);
                // sb3-contrib's episode_starts; a stream's first step has its reset in state0.
                episode_start[row] = f32::from(u8::from(i % t_len > 0 && rollout.done[i - 1]));
                valid.push(row as u32);
            }
        }
        // The per-step tensors are already on the model's device.
        let dev = &steps.obs.device().clone();
        Ok(SequenceBatch {
            obs: Tensor::from_vec(obs, (n_seq * max_len, raw), dev)?,
            episode_start: Tensor::from_vec(episode_start, (n_seq, max_len), dev)?,
            state0: Tensor::from_vec(state0, (n_seq, d), dev)?,
            valid: Tensor::from_vec(valid, idx.len(), dev)?,
            steps,
        })
    }
}

/// 0..len rotated at a uniformly random split point (sb3-contrib's "shuffle" that keeps the
/// sequence order), reusing `perm`.
pub fn rotate(perm: &mut Vec<usize>, len: usize, rng: &mut ChaCha8Rng) {
    let split = rng.random_range(0..len.max(1));
    perm.clear();
    perm.extend((split..len).chain(0..split));
}

#[cfg(test)]
mod tests {
    use super::*;
    use soap_common::candle_core::{DType, Device};
    use soap_common::trajectory::RolloutShape;

    /// Sequences split at the minibatch start, env boundaries and episode starts; padding rows
    /// are excluded; each sequence starts from the replayed state of its first step.
    #[test]
    fn sequences_split_where_recurrent_ppo_splits_them() {
        let shape = RolloutShape {
            n_envs: 2,
            n_steps: 4,
            n_options: 1,
            obs_dim: 1,
            act_dim: 1,
            state_dim: 2,
            frame_stack: 0,
        };
        let mut r = Rollout::new(shape);
        r.obs.iter_mut().enumerate().for_each(|(i, o)| *o = i as f32);
        r.done[1] = true; // env 0 ends an episode after t = 1
        let seq = Sequences {
            states: (0..8).flat_map(|i| [i as f32, -(i as f32)]).collect(),
            state_dim: 2,
            act: ActOut::default(),
        };
        // Rotated at 3: [3, 4, 5, 6, 7, 0, 1, 2]; minibatch [3, 4, 5, 6, 7, 0].
        let idx = [3, 4, 5, 6, 7, 0];
        let z = |shape: &[usize]| Tensor::zeros(shape, DType::F32, &Device::Cpu).unwrap();
        let steps = Minibatch {
            obs: z(&[6, 1]),
            actions: Tensor::zeros(6, DType::U32, &Device::Cpu).unwrap(),
            zeta: z(&[6, 1]),
            alpha: z(&[6]),
            log_pi_old: z(&[6, 1]),
            psi_old: z(&[6, 1, 1]),
            returns: z(&[6, 1]),
            values_old: z(&[6, 1]),
            adv: z(&[6, 1]),
            joint: None,
            prev_option: None,
        };
        let b = seq.batch(&r, &idx, steps).unwrap();
        // Sequences: [3] (env 0's tail), [4, 5, 6, 7] (env 1), [0] (env 0's head): L = 4.
        assert_eq!(b.episode_start.dims(), &[3, 4]);
        assert_eq!(b.valid.to_vec1::<u32>().unwrap(), vec![0, 4, 5, 6, 7, 8]);
        assert_eq!(
            b.state0.to_vec2::<f32>().unwrap(),
            vec![vec![3.0, -3.0], vec![4.0, -4.0], vec![0.0, -0.0]]
        );
        let obs = b.obs.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert_eq!(obs, vec![3.0, 0.0, 0.0, 0.0, 4.0, 5.0, 6.0, 7.0, 0.0, 0.0, 0.0, 0.0]);
        // Step 2 follows env 0's done: it opens a sequence, flagged as an episode start.
        let head = seq.batch(&r, &[0, 1, 2, 3], b.steps.clone()).unwrap();
        assert_eq!(
            head.episode_start.to_vec2::<f32>().unwrap(),
            vec![vec![0.0, 0.0], vec![1.0, 0.0]]
        );
        assert_eq!(head.valid.to_vec1::<u32>().unwrap(), vec![0, 1, 2, 3]);
        assert_eq!(head.state0.to_vec2::<f32>().unwrap()[1], vec![2.0, -2.0]);
    }
}
