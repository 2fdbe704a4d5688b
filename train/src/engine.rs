//! The minibatch step behind [`crate::update`]: loss → gradient → clip → Adam, the gradient either
//! by candle autograd (the reference, ARCHITECTURE.md, "Optimisation and logged figures") or by
//! the fast path of [`soap_common::fast`] ("The fast learner"), chosen with `--backend`. Both
//! clip and step the same flat parameter buffer with the same Adam.
//!
//! Both take the same gathered [`FlatBatch`], so the samples, their order and the update's
//! control flow (non-finite skips, target_kl) do not depend on the backend.

use std::ops::Range;

use anyhow::{Context, Result};
use soap_common::algo::ppo_lstm::{recurrent_ppo_loss, SequenceBatch};
use soap_common::config::Algo;
use soap_common::fast::{FastLoss, FastTrainer, FlatBatch};
use soap_common::loss::{LossCoefs, LossOutput};
use soap_common::optim::{clip_grad_norm, NormSum};

use crate::agent::Agent;

/// Which implementation runs the minibatch steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Hand-written forward/backward on a flat buffer, threaded over the minibatch.
    #[default]
    Fast,
    /// candle autograd on the candle model (the reference).
    Candle,
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(match self {
            Self::Fast => "fast",
            Self::Candle => "candle",
        })
    }
}

/// Threads the learner uses when not told: every core the process may run on.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The state of one backend across minibatches.
pub enum Engine {
    /// candle: the last loss, then its gradient in the flat layout.
    Candle {
        /// The loss of the last evaluated minibatch.
        pending: Option<LossOutput>,
        /// Its clipped gradient, laid out as the agent's [`soap_common::optim::FlatParams`].
        grads: Vec<f32>,
        /// The parameter ranges that gradient covers (empty until [`Engine::clip`]).
        active: Vec<Range<usize>>,
    },
    /// The fast path (built at the first update, when the agent is known).
    Fast {
        /// Threads to build it with.
        threads: usize,
        /// The trainer, once built.
        trainer: Option<Box<FastTrainer>>,
    },
}

impl Engine {
    /// A backend with `threads` threads (the candle path runs on the calling thread).
    pub fn new(backend: Backend, threads: usize) -> Self {
        match backend {
            Backend::Candle => Self::Candle {
                pending: None,
                grads: Vec::new(),
                active: Vec::new(),
            },
            Backend::Fast => Self::Fast {
                threads: threads.max(1),
                trainer: None,
            },
        }
    }

    /// Start of an update: the fast path builds its trainer the first time.
    pub fn begin(&mut self, agent: &Agent) -> Result<()> {
        if let Self::Fast {
            threads,
            trainer: trainer @ None,
        } = self
        {
            *trainer = Some(Box::new(
                FastTrainer::new(&agent.spec, &agent.params, *threads).context("fast learner")?,
            ));
        }
        Ok(())
    }

    /// End of an update: the candle variables are brought up to the flat parameters the fast
    /// path stepped (the candle path writes them at every step).
    pub fn end(&mut self, agent: &mut Agent) -> Result<()> {
        if let Self::Fast { .. } = self {
            agent
                .params
                .push()
                .context("fast learner: write the candle variables")?;
        }
        Ok(())
    }

    /// The loss of `algo` on `mb` with the current parameters, and what is logged of it.
    pub fn evaluate(&mut self, agent: &Agent, algo: Algo, mb: &FlatBatch, coefs: &LossCoefs) -> Result<FastLoss> {
        match self {
            Self::Candle { pending, active, .. } => {
                active.clear();
                let batch = mb
                    .to_minibatch(
                        algo,
                        &agent.spec.action_space,
                        agent.spec.n_options,
                        agent.model.device(),
                    )
                    .context("minibatch")?;
                let Some(loss) = soap_common::algo::of(algo).candle_loss() else {
                    anyhow::bail!("{algo} minibatches are sequences (evaluate_sequences)")
                };
                let out = loss(&agent.model, &batch, coefs).context("loss")?;
                Ok(keep_pending(pending, out))
            }
            Self::Fast { trainer, .. } => trainer
                .as_mut()
                .context("fast learner used before begin()")?
                .loss_and_grad(&agent.params.values, algo, mb, coefs)
                .context("loss"),
        }
    }

    /// `ppo-lstm`'s loss on the sequences of one minibatch (docs/comparison-algorithms.md,
    /// "Training through time"): always candle autograd, which back-propagates through the LSTMs.
    pub fn evaluate_sequences(&mut self, agent: &Agent, batch: &SequenceBatch, coefs: &LossCoefs) -> Result<FastLoss> {
        match self {
            Self::Candle { pending, active, .. } => {
                active.clear();
                let out = recurrent_ppo_loss(&agent.model, batch, coefs).context("loss")?;
                Ok(keep_pending(pending, out))
            }
            Self::Fast { .. } => anyhow::bail!("the fast backend has no LSTM; ppo-lstm trains on candle"),
        }
    }

    /// Gradient of the last loss clipped to `max_norm`; returns the norm before clipping.
    pub fn clip(&mut self, agent: &Agent, max_norm: f64) -> Result<f64> {
        self.backward(agent)?;
        match self {
            Self::Candle { grads, active, .. } => {
                anyhow::ensure!(!active.is_empty(), "clip before evaluate");
                Ok(clip_grad_norm(grads, active, max_norm, NormSum::Sequential))
            }
            Self::Fast { trainer, .. } => Ok(trainer.as_mut().context("fast learner")?.clip(max_norm)),
        }
    }

    /// Candle's backward pass of the last evaluated loss, gathered into the flat gradient
    /// ([`Engine::clip`] runs it when this was not called); the fast path has its gradient
    /// already.
    pub fn backward(&mut self, agent: &Agent) -> Result<()> {
        if let Self::Candle { pending, grads, active } = self {
            if let Some(out) = pending.take() {
                let store = out.loss.backward().context("backward")?;
                agent.params.gather_grads(&store, grads, active).context("gradient")?;
            }
        }
        Ok(())
    }

    /// The fast path's seconds of its last forward pass with the loss and of its backward pass
    /// (on the first slice); `None` on candle.
    pub fn slice_secs(&self) -> Option<(f64, f64)> {
        match self {
            Self::Fast { trainer: Some(t), .. } => Some(t.slice_secs()),
            _ => None,
        }
    }

    /// One Adam step with the clipped gradient.
    pub fn step(&mut self, agent: &mut Agent) -> Result<()> {
        let Agent { params, adam, .. } = agent;
        match self {
            Self::Candle { grads, active, .. } => {
                anyhow::ensure!(!active.is_empty(), "step before clip");
                adam.step(&mut params.values, grads, active);
                active.clear();
                params.push().context("write the candle variables")
            }
            Self::Fast { trainer, .. } => {
                let t = trainer.as_ref().context("fast learner")?;
                adam.step(&mut params.values, t.grads(), t.active());
                Ok(())
            }
        }
    }
}

/// Keeps `out` for the backward pass and returns its logged scalars.
fn keep_pending(pending: &mut Option<LossOutput>, out: LossOutput) -> FastLoss {
    let scalars = FastLoss {
        loss: out.loss.to_scalar::<f32>().unwrap_or(f32::NAN),
        stats: out.stats,
    };
    *pending = Some(out);
    scalars
}
