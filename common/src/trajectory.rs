//! The trajectory format: what an actor records per step for one rollout.
//!
//! Env-major layout (`[e][t][..]`) so every environment stream is one contiguous slice per field,
//! which is what the backward pass ([`crate::option_math`]) walks. Actions are f32 (a discrete
//! action is its index) so discrete and continuous envs share one format. The per-step fields
//! are listed once ([`F32_FIELDS`], [`FLAG_FIELDS`]) with their widths; everything that walks
//! every field (allocation, [`Rollout::concat`], [`Rollout::split_envs`], the wire codec) uses them.
use crate::option_math::StreamInputs;
use serde::{Deserialize, Serialize};

/// Sizes of one rollout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RolloutShape {
    /// Environments (streams).
    pub n_envs: usize,
    /// Steps per stream.
    pub n_steps: usize,
    /// Options n.
    pub n_options: usize,
    /// f32s per raw observation.
    pub obs_dim: usize,
    /// f32s per action (1 for discrete).
    pub act_dim: usize,
    /// f32s of per-env acting state at the rollout's first step ([`Rollout::state0`]); 0 for
    /// algorithms without such state (SOAP, PPOEM, PPO, PPOC). DAC: n, the previous option;
    /// `ppo-lstm`: 4H, h and c of the actor and critic LSTMs.
    #[serde(default)]
    pub state_dim: usize,
    /// Frames k per observation when observations are frame stacks (Atari: 4 frames of 84×84,
    /// `obs_dim` = k · frame length, oldest frame first); 0 or 1 when they are not. Only the
    /// wire codec reads it, to send each frame once instead of k times.
    #[serde(default)]
    pub frame_stack: usize,
}

impl RolloutShape {
    /// Steps in the whole rollout.
    pub fn len(&self) -> usize {
        self.n_envs * self.n_steps
    }

    /// True when the rollout holds no steps.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Values per frame when observations are stacks of `frame_stack` > 1 whole, non-empty
    /// frames; `None` otherwise (including an `obs_dim` that k does not divide).
    pub fn frame_len(&self) -> Option<usize> {
        let k = self.frame_stack;
        (k > 1 && self.obs_dim > 0 && self.obs_dim.is_multiple_of(k)).then(|| self.obs_dim / k)
    }
}

/// One rollout of `n_envs` streams × `n_steps` steps, with the behaviour policy's quantities.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    /// Sizes.
    pub shape: RolloutShape,
    /// Raw observation s_t, E×T×obs_dim.
    pub obs: Vec<f32>,
    /// Action a_t, E×T×act_dim.
    pub actions: Vec<f32>,
    /// Reward r_t, E×T.
    pub reward: Vec<f32>,
    /// Episode terminated after step t, E×T.
    pub terminated: Vec<bool>,
    /// Episode truncated after step t, E×T.
    pub truncated: Vec<bool>,
    /// `terminated || truncated`, E×T (kept so the backward pass borrows it directly).
    pub done: Vec<bool>,
    /// Causal option distribution ζ_t, E×T×n.
    pub zeta: Vec<f32>,
    /// log π_θ(a_t | s_t, z), E×T×n.
    pub log_pi: Vec<f32>,
    /// π_ψ(z' | s_t, a_t, z), E×T×n×n.
    pub psi: Vec<f32>,
    /// V(s_t, z), E×T×n.
    pub value: Vec<f32>,
    /// Vnext_t[z']: 0 if terminated, V(final_obs) if truncated, V_{t+1} inside,
    /// the bootstrap V(s_T) at the end. E×T×n.
    pub value_next: Vec<f32>,
    /// Weights version that produced this rollout.
    pub version: u64,
    /// Per-env acting state before the first step, E×state_dim (empty when `state_dim` is 0).
    /// DAC: the one-hot of the option z_{−1} each env acted with just before the rollout, or
    /// all zeros when its first step starts an episode (docs/comparison-algorithms.md, "On the wire: state0").
    /// `ppo-lstm`: the
    /// LSTM states the policy fed into step 0, already reset if an episode starts there ("Recurrent acting and
    /// state0").
    #[serde(default)]
    pub state0: Vec<f32>,
}

/// How many values a field holds per step, in terms of the rollout's sizes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Width {
    /// One value per step (reward, flags).
    One,
    /// `obs_dim` values per step.
    Obs,
    /// `act_dim` values per step.
    Act,
    /// n values per step (one per option).
    Options,
    /// n × n values per step (option transitions).
    OptionPairs,
}

impl Width {
    /// Values per step for `shape`.
    pub fn of(self, shape: &RolloutShape) -> usize {
        match self {
            Width::One => 1,
            Width::Obs => shape.obs_dim,
            Width::Act => shape.act_dim,
            Width::Options => shape.n_options,
            Width::OptionPairs => shape.n_options * shape.n_options,
        }
    }
}

/// One per-step field of a [`Rollout`]: its name (as on the wire), width and accessors. The
/// rollout's field list is written once, in [`F32_FIELDS`] and [`FLAG_FIELDS`]; allocation,
/// concatenation, splitting and the wire codec's shape checks all walk these tables.
#[derive(Clone, Copy)]
pub struct Field<T: 'static> {
    /// The field's name (the `TrajectoryChunk` field of the same name).
    pub name: &'static str,
    /// Values per step.
    pub width: Width,
    /// Borrows the field.
    pub get: fn(&Rollout) -> &Vec<T>,
    /// Borrows the field mutably.
    pub get_mut: fn(&mut Rollout) -> &mut Vec<T>,
}

impl<T> Field<T> {
    /// Values this field holds in a rollout of `shape`.
    pub fn len(&self, shape: &RolloutShape) -> usize {
        shape.len() * self.width.of(shape)
    }
}

macro_rules! fields {
    ($t:ty: $($name:ident => $width:ident),* $(,)?) => {
        [$(Field::<$t> {
            name: stringify!($name),
            width: Width::$width,
            get: |r| &r.$name,
            get_mut: |r| &mut r.$name,
        }),*]
    };
}

/// The f32 fields of a rollout, in wire order.
pub const F32_FIELDS: [Field<f32>; 8] = fields!(f32:
    obs => Obs,
    actions => Act,
    reward => One,
    zeta => Options,
    log_pi => Options,
    psi => OptionPairs,
    value => Options,
    value_next => Options,
);

/// The per-step flags of a rollout (`done` is derived from the other two).
pub const FLAG_FIELDS: [Field<bool>; 3] = fields!(bool:
    terminated => One,
    truncated => One,
    done => One,
);

impl Rollout {
    /// A rollout of `shape` whose fields are all empty (to be filled field by field).
    fn empty(shape: RolloutShape, version: u64) -> Self {
        Self {
            shape,
            obs: Vec::new(),
            actions: Vec::new(),
            reward: Vec::new(),
            terminated: Vec::new(),
            truncated: Vec::new(),
            done: Vec::new(),
            zeta: Vec::new(),
            log_pi: Vec::new(),
            psi: Vec::new(),
            value: Vec::new(),
            value_next: Vec::new(),
            version,
            state0: Vec::new(),
        }
    }

    /// A zeroed rollout of the given shape.
    pub fn new(shape: RolloutShape) -> Self {
        let mut r = Self::empty(shape, 0);
        for f in F32_FIELDS {
            *(f.get_mut)(&mut r) = vec![0.0; f.len(&shape)];
        }
        for f in FLAG_FIELDS {
            *(f.get_mut)(&mut r) = vec![false; f.len(&shape)];
        }
        r.state0 = vec![0.0; shape.n_envs * shape.state_dim];
        r
    }

    /// Env-major rollouts of equal step counts side by side: each field is the parts' fields
    /// in order, the version the oldest part's (its behaviour probabilities are the oldest).
    ///
    /// # Panics
    /// When `parts` is empty.
    pub fn concat(parts: &[Rollout]) -> Rollout {
        let mut out = Self::empty(parts[0].shape, 0);
        out.concat_from(parts);
        out
    }

    /// [`Rollout::concat`] into `self`, reusing its buffers: a rollout of frame stacks is large,
    /// and fresh buffers would fault its pages in afresh every time.
    ///
    /// # Panics
    /// When `parts` is empty.
    pub fn concat_from(&mut self, parts: &[Rollout]) {
        self.shape = RolloutShape {
            n_envs: parts.iter().map(|p| p.shape.n_envs).sum(),
            ..parts[0].shape
        };
        self.version = parts.iter().map(|p| p.version).min().unwrap_or(0);
        fn cat<T: Copy>(out: &mut Rollout, parts: &[Rollout], f: &Field<T>) {
            let len = f.len(&out.shape);
            let dst = (f.get_mut)(out);
            dst.clear();
            dst.reserve_exact(len);
            for p in parts {
                dst.extend_from_slice((f.get)(p));
            }
        }
        F32_FIELDS.iter().for_each(|f| cat(self, parts, f));
        FLAG_FIELDS.iter().for_each(|f| cat(self, parts, f));
        self.state0.clear();
        self.state0.extend(parts.iter().flat_map(|p| p.state0.iter().copied()));
    }

    /// The first `k` env streams and the rest.
    ///
    /// # Panics
    /// When `k > n_envs`.
    pub fn split_envs(&self, k: usize) -> (Rollout, Rollout) {
        let part = |envs: std::ops::Range<usize>| {
            let s = self.shape;
            let mut out = Self::empty(
                RolloutShape {
                    n_envs: envs.len(),
                    ..s
                },
                self.version,
            );
            let steps = envs.start * s.n_steps..envs.end * s.n_steps;
            fn cut<T: Copy>(out: &mut Rollout, src: &Rollout, steps: &std::ops::Range<usize>, f: &Field<T>) {
                let w = f.width.of(&src.shape);
                *(f.get_mut)(out) = (f.get)(src)[steps.start * w..steps.end * w].to_vec();
            }
            F32_FIELDS.iter().for_each(|f| cut(&mut out, self, &steps, f));
            FLAG_FIELDS.iter().for_each(|f| cut(&mut out, self, &steps, f));
            let d = s.state_dim;
            out.state0 = self.state0[envs.start * d..envs.end * d].to_vec();
            out
        };
        (part(0..k), part(k..self.shape.n_envs))
    }

    /// Flat step index of (env, t).
    pub fn index(&self, env: usize, t: usize) -> usize {
        env * self.shape.n_steps + t
    }

    /// The backward-pass view of stream `env`.
    pub fn stream(&self, env: usize, gamma: f32, gae_lambda: f32) -> StreamInputs<'_, f32> {
        let (t_len, n) = (self.shape.n_steps, self.shape.n_options);
        let steps = env * t_len..(env + 1) * t_len;
        let per = |k: usize| steps.start * k..steps.end * k;
        StreamInputs {
            n,
            gamma,
            gae_lambda,
            zeta: &self.zeta[per(n)],
            log_pi: &self.log_pi[per(n)],
            psi: &self.psi[per(n * n)],
            reward: &self.reward[steps.clone()],
            done: &self.done[steps.clone()],
            value: &self.value[per(n)],
            value_next: &self.value_next[per(n)],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rollout(n_envs: usize) -> Rollout {
        let shape = RolloutShape {
            n_envs,
            n_steps: 3,
            n_options: 2,
            obs_dim: 2,
            act_dim: 1,
            state_dim: 2,
            // Carried through splits and concatenations like every other size.
            frame_stack: 2,
        };
        let mut r = Rollout::new(shape);
        for (i, x) in r.state0.iter_mut().enumerate() {
            *x = i as f32;
        }
        for f in F32_FIELDS {
            for (i, x) in (f.get_mut)(&mut r).iter_mut().enumerate() {
                *x = i as f32 + f.name.len() as f32 * 0.5;
            }
        }
        let last = r.shape.len() - 1;
        r.terminated[1] = true;
        r.done[1] = true;
        r.truncated[last] = true;
        r.done[last] = true;
        r.version = 3;
        r
    }

    #[test]
    fn new_sizes_every_field_by_its_width() {
        let r = rollout(2);
        assert_eq!(r.psi.len(), 2 * 3 * 4);
        assert_eq!(r.obs.len(), 2 * 3 * 2);
        assert_eq!(r.done.len(), 6);
    }

    #[test]
    fn split_then_concat_is_identity() {
        let r = rollout(5);
        let (a, b) = r.split_envs(2);
        assert_eq!((a.shape.n_envs, b.shape.n_envs), (2, 3));
        assert_eq!(a.obs[..], r.obs[..2 * 3 * 2]);
        assert_eq!(b.psi[..], r.psi[2 * 3 * 4..]);
        assert_eq!((a.state0.len(), &b.state0[..]), (2 * 2, &r.state0[2 * 2..]));
        assert_eq!((a.shape.frame_stack, b.shape.frame_len()), (2, Some(1)));
        assert_eq!(Rollout::concat(&[a, b]), r);
    }

    #[test]
    fn concat_takes_the_oldest_version() {
        let mut a = rollout(1);
        a.version = 9;
        let c = Rollout::concat(&[a, rollout(2)]);
        assert_eq!((c.version, c.shape.n_envs), (3, 3));
    }
}
