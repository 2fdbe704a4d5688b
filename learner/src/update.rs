//! One learner update, top to bottom as CleanRL writes it: backward pass → flatten →
//! epochs × shuffled minibatches → loss → backward → clip → Adam → log.
use crate::agent::Agent;
use crate::minibatch::MinibatchBuilder;
use crate::targets::Targets;
use anyhow::{Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use soap_common::config::{Algo, TrainConfig};
use soap_common::loss::{ppo_loss, ppoem_loss, soap_loss, LossCoefs, LossOutput};
use soap_common::optim::clip_grad_norm;
use soap_common::trajectory::Rollout;

/// Means over the minibatches of one update (what SB3/CleanRL log per update).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// Policy loss.
    pub policy_loss: f64,
    /// Value loss.
    pub value_loss: f64,
    /// Per-option entropy.
    pub entropy: f64,
    /// approx_kl.
    pub approx_kl: f64,
    /// clipfrac.
    pub clipfrac: f64,
    /// Explained variance of the rollout's values.
    pub explained_variance: f64,
    /// Learning rate used.
    pub learning_rate: f64,
    /// Gradient steps taken (fewer than epochs × minibatches when target_kl stopped early).
    pub grad_steps: u64,
}

/// The update's reusable buffers and its shuffling RNG (checkpointed for bit-exact resume).
pub struct Updater {
    targets: Targets,
    builder: MinibatchBuilder,
    perm: Vec<usize>,
    /// Minibatch shuffling RNG.
    pub rng: ChaCha8Rng,
}

impl Updater {
    /// Shuffling seeded from the run seed, on its own stream.
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2);
        Self::with_rng(rng)
    }

    /// Resumes with a saved RNG.
    pub fn with_rng(rng: ChaCha8Rng) -> Self {
        Self {
            targets: Targets::default(),
            builder: MinibatchBuilder::default(),
            perm: Vec::new(),
            rng,
        }
    }

    /// Trains `agent` on `rollout`; `progress_remaining` (1 → 0) drives the lr/clip schedules.
    pub fn update(
        &mut self,
        agent: &mut Agent,
        config: &TrainConfig,
        rollout: &Rollout,
        progress_remaining: f64,
    ) -> Result<UpdateStats> {
        let p = &config.ppo;
        self.targets
            .compute(config.algo, rollout, p.gamma as f32, p.gae_lambda as f32);
        let learning_rate = p.learning_rate.value(progress_remaining);
        agent.adam.set_lr(learning_rate);
        let coefs = LossCoefs {
            clip_coef: p.clip_range.value(progress_remaining),
            ent_coef: p.ent_coef,
            vf_coef: p.vf_coef,
            norm_adv: p.norm_adv,
        };
        let len = rollout.shape.len();
        let mb_size = config.minibatch_size();
        let action_space = agent.spec.action_space.clone();
        let mut sums = UpdateStats::default();
        let mut minibatches = 0u64;
        'epochs: for _ in 0..p.n_epochs {
            shuffle(&mut self.perm, len, &mut self.rng);
            for idx in self.perm.chunks(mb_size) {
                let mb = self
                    .builder
                    .build(config.algo, &action_space, rollout, &self.targets, idx)?;
                let out: LossOutput = match config.algo {
                    Algo::Soap => soap_loss(&agent.model, &mb, &coefs),
                    Algo::Ppoem => ppoem_loss(&agent.model, &mb, &coefs),
                    Algo::Ppo => ppo_loss(&agent.model, &mb, &coefs),
                }
                .context("loss")?;
                minibatches += 1;
                sums.policy_loss += out.policy_loss as f64;
                sums.value_loss += out.value_loss as f64;
                sums.entropy += out.entropy as f64;
                sums.approx_kl += out.approx_kl as f64;
                sums.clipfrac += out.clipfrac as f64;
                // SB3 checks the KL before stepping on this minibatch.
                if p.target_kl.is_some_and(|kl| out.approx_kl as f64 > 1.5 * kl) {
                    break 'epochs;
                }
                let mut grads = out.loss.backward().context("backward")?;
                clip_grad_norm(&mut grads, agent.adam.vars(), p.max_grad_norm).context("grad clip")?;
                agent.adam.step(&grads).context("adam step")?;
                sums.grad_steps += 1;
            }
        }
        let m = minibatches.max(1) as f64;
        Ok(UpdateStats {
            policy_loss: sums.policy_loss / m,
            value_loss: sums.value_loss / m,
            entropy: sums.entropy / m,
            approx_kl: sums.approx_kl / m,
            clipfrac: sums.clipfrac / m,
            explained_variance: self.targets.explained_variance(rollout),
            learning_rate,
            grad_steps: sums.grad_steps,
        })
    }
}

/// A uniformly random permutation of 0..len (Fisher-Yates), reusing `perm`.
fn shuffle(perm: &mut Vec<usize>, len: usize, rng: &mut ChaCha8Rng) {
    perm.clear();
    perm.extend(0..len);
    for i in (1..len).rev() {
        let j = rng.random_range(0..=i);
        perm.swap(i, j);
    }
}
