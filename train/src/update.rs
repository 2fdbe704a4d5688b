//! One learner update, top to bottom as CleanRL writes it: backward pass → flatten →
//! epochs × shuffled minibatches → loss → backward → clip → Adam → log. The minibatch step
//! itself is the [`Engine`]'s (candle autograd or the fast path, ARCHITECTURE.md, "The fast learner").
use crate::agent::Agent;
use crate::engine::{default_threads, Backend, Engine};
use crate::recurrent::{rotate, Sequences};
use anyhow::{bail, Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use soap_common::config::{Algo, TrainConfig};
use soap_common::fast::{FastLoss, FlatBatch};
use soap_common::loss::{LossCoefs, LossStats};
use soap_common::model::Features;
use soap_common::option_math::Targets;
use soap_common::timing::{lap, PhaseTimes};
use soap_common::trajectory::Rollout;
use std::time::Instant;

/// Means over the minibatches of one update (what SB3/CleanRL log per update).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// The loss scalars' means over the minibatches stepped on.
    pub losses: LossStats,
    /// Explained variance of the rollout's values.
    pub explained_variance: f64,
    /// Learning rate used.
    pub learning_rate: f64,
    /// Gradient steps taken (fewer than epochs × minibatches when target_kl stopped early).
    pub grad_steps: u64,
    /// Minibatches whose loss or gradient norm was not finite: their step was not applied.
    pub skipped: u64,
}

/// Consecutive minibatches with a non-finite loss or gradient after which the run stops: by
/// then the parameters are not recovering, and further steps would only be skipped too.
pub const MAX_NON_FINITE: u64 = 32;

/// The update's reusable buffers, its minibatch engine and its shuffling RNG (checkpointed for
/// bit-exact resume).
pub struct Updater {
    targets: Targets<f32>,
    batch: FlatBatch,
    engine: Engine,
    backend: Backend,
    threads: usize,
    perm: Vec<usize>,
    /// Minibatch shuffling RNG.
    pub rng: ChaCha8Rng,
    /// Non-finite minibatches in a row, across updates.
    non_finite_run: u64,
    /// `ppo-lstm`'s replayed LSTM states and sequence batches (docs/comparison-algorithms.md, "Training through time").
    sequences: Sequences,
    /// Where the updates' time went since the last [`Updater::take_times`].
    times: PhaseTimes,
}

/// Whether the fast path implements `algo` on `agent`'s network: not PPOC, DAC (sampled
/// options) or `ppo-lstm`; MLP trunks on flattened observations (no empty trunk there) or a
/// NatureCNN, and only a model on the CPU (the fast path is CPU code; ARCHITECTURE.md, "CUDA").
fn fast_covers(algo: Algo, agent: &Agent) -> bool {
    let spec = &agent.spec;
    // Flattened inputs with hidden layers everywhere, or a NatureCNN (whose trunks may be empty).
    let net = match spec.features {
        Features::Flatten => [&spec.pi_hidden, &spec.vf_hidden, &spec.transition_hidden]
            .iter()
            .all(|w| !w.is_empty()),
        Features::NatureCnn { .. } => true,
    };
    agent.model.device().is_cpu() && net && !(algo.samples_options() || algo.is_recurrent())
}

impl Updater {
    /// Shuffling seeded from the run seed, on its own stream.
    pub fn new(seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(2);
        Self::with_rng(rng)
    }

    /// Resumes with a saved RNG (the fast backend on every available core).
    pub fn with_rng(rng: ChaCha8Rng) -> Self {
        let threads = default_threads();
        Self {
            targets: Targets::default(),
            batch: FlatBatch::default(),
            engine: Engine::new(Backend::Fast, threads),
            backend: Backend::Fast,
            threads,
            perm: Vec::new(),
            rng,
            non_finite_run: 0,
            sequences: Sequences::default(),
            times: PhaseTimes::default(),
        }
    }

    /// The seconds the updates spent per phase (targets, gather, forward, backward, reduce,
    /// optimizer) since the last call.
    pub fn take_times(&mut self) -> PhaseTimes {
        std::mem::take(&mut self.times)
    }

    /// Runs the minibatch steps on `backend` with `threads` threads (the fast path's; ≥ 1).
    pub fn with_engine(mut self, backend: Backend, threads: usize) -> Self {
        self.threads = threads.max(1);
        self.backend = backend;
        self.engine = Engine::new(backend, self.threads);
        self
    }

    /// As [`Updater::with_engine`] for `algo` on `spec`'s network: the fast path covers SOAP,
    /// PPOEM and PPO on MLPs and NatureCNNs, so PPOC, DAC and `ppo-lstm` (no LSTM in the fast
    /// path) run on candle whatever `backend` says (and summary.json records "candle").
    pub fn with_engine_for(self, algo: Algo, agent: &Agent, backend: Backend, threads: usize) -> Self {
        let backend = if fast_covers(algo, agent) {
            backend
        } else {
            Backend::Candle
        };
        self.with_engine(backend, threads)
    }

    /// Falls back to the candle engine when the fast path does not implement `algo`; guards
    /// updaters built without the algo (tests, benches).
    fn candle_unless_fast(&mut self, algo: Algo, agent: &Agent) {
        if !fast_covers(algo, agent) && self.backend != Backend::Candle {
            self.backend = Backend::Candle;
            self.engine = Engine::new(Backend::Candle, self.threads);
        }
    }

    /// The backend and thread count in use (recorded in summary.json).
    pub fn engine(&self) -> (Backend, usize) {
        (self.backend, self.threads)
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
        let (gamma, gae_lambda) = (p.gamma as f32, p.gae_lambda as f32);
        let mut clock = Instant::now();
        self.candle_unless_fast(config.algo, agent);
        let streams: Vec<_> = (0..rollout.shape.n_envs)
            .map(|e| rollout.stream(e, gamma, gae_lambda))
            .collect();
        let backward = soap_common::algo::of(config.algo).backward(!rollout.state0.is_empty());
        self.targets.compute_with_state0(backward, &streams, &rollout.state0);
        self.times.targets_s += lap(&mut clock);
        let learning_rate = p.learning_rate.value(progress_remaining);
        agent.adam.set_lr(learning_rate);
        let coefs = loss_coefs(config, progress_remaining);
        let mut tally = Tally::default();
        if config.algo.is_recurrent() {
            self.sequences.prepare(agent, rollout)?;
        }
        self.engine.begin(agent)?;
        let mut perm = std::mem::take(&mut self.perm);
        let done = self.epochs(agent, config, rollout, &coefs, &mut perm, &mut tally);
        self.perm = perm;
        done?;
        self.engine.end(agent)?;
        let m = tally.minibatches.max(1) as f64;
        Ok(UpdateStats {
            losses: tally.sums.mean(m),
            explained_variance: self.targets.explained_variance(&rollout.zeta, &rollout.value),
            learning_rate,
            grad_steps: tally.grad_steps,
            skipped: tally.skipped,
        })
    }

    /// `n_epochs` passes over the rollout in minibatches, each pass in a new order (`perm`):
    /// shuffled samples, or for `ppo-lstm` a rotation that keeps sequences whole.
    fn epochs(
        &mut self,
        agent: &mut Agent,
        config: &TrainConfig,
        rollout: &Rollout,
        coefs: &LossCoefs,
        perm: &mut Vec<usize>,
        tally: &mut Tally,
    ) -> Result<()> {
        let len = rollout.shape.len();
        for _ in 0..config.ppo.n_epochs {
            match config.algo.is_recurrent() {
                true => rotate(perm, len, &mut self.rng),
                false => shuffle(perm, len, &mut self.rng),
            }
            for idx in perm.chunks(config.minibatch_size()) {
                let mb = Minibatch { rollout, idx, coefs };
                if self.minibatch(agent, config, mb, tally)? == Flow::StopEpochs {
                    return Ok(());
                }
            }
        }
        Ok(())
    }

    /// One minibatch: its loss, and unless that or its gradient is not finite, the clipped
    /// Adam step; [`Flow::StopEpochs`] when `target_kl` ends the update (SB3 checks the KL
    /// before stepping on the minibatch).
    fn minibatch(
        &mut self,
        agent: &mut Agent,
        config: &TrainConfig,
        mb: Minibatch<'_>,
        tally: &mut Tally,
    ) -> Result<Flow> {
        let p = &config.ppo;
        let mut clock = Instant::now();
        self.batch.gather(config.algo, mb.rollout, &self.targets, mb.idx);
        self.times.gather_s += lap(&mut clock);
        let out = match config.algo.is_recurrent() {
            true => sequence_loss(&self.batch, &mut self.sequences, &mut self.engine, agent, config, mb)?,
            false => self.engine.evaluate(agent, config.algo, &self.batch, mb.coefs)?,
        };
        let evaluated = lap(&mut clock);
        let (forward, backward) = self.engine.slice_secs().unwrap_or((evaluated, 0.0));
        self.times.forward_s += forward;
        self.times.backward_s += backward;
        self.times.reduce_s += (evaluated - forward - backward).max(0.0);
        // A non-finite loss or gradient would turn every parameter into NaN through Adam's
        // moments: such a minibatch is not stepped on nor logged, only counted, and the run
        // stops if it persists.
        if !out.loss.is_finite() {
            skip(
                &mut self.non_finite_run,
                &mut self.engine,
                agent,
                &mut tally.skipped,
                f64::NAN,
            )?;
            return Ok(Flow::Next);
        }
        tally.minibatches += 1;
        tally.sums.add(&out.stats);
        if p.target_kl.is_some_and(|kl| out.stats.approx_kl as f64 > 1.5 * kl) {
            return Ok(Flow::StopEpochs);
        }
        self.engine.backward(agent)?;
        self.times.backward_s += lap(&mut clock);
        let norm = self.engine.clip(agent, p.max_grad_norm)?;
        if !norm.is_finite() {
            skip(
                &mut self.non_finite_run,
                &mut self.engine,
                agent,
                &mut tally.skipped,
                norm,
            )?;
            return Ok(Flow::Next);
        }
        self.non_finite_run = 0;
        self.engine.step(agent)?;
        self.times.optimizer_s += lap(&mut clock);
        tally.grad_steps += 1;
        Ok(Flow::Next)
    }
}

/// What an update counts over its minibatches.
#[derive(Default)]
struct Tally {
    sums: LossStats,
    minibatches: u64,
    grad_steps: u64,
    skipped: u64,
}

/// Whether the update goes on after a minibatch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Flow {
    /// The next minibatch.
    Next,
    /// `target_kl` was exceeded: no more minibatches this update.
    StopEpochs,
}

/// SB3's loss coefficients for `config` at `progress_remaining` (the clip range's schedule).
fn loss_coefs(config: &TrainConfig, progress_remaining: f64) -> LossCoefs {
    let p = &config.ppo;
    LossCoefs {
        clip_coef: p.clip_range.value(progress_remaining),
        ent_coef: p.ent_coef,
        vf_coef: p.vf_coef,
        norm_adv: p.norm_adv,
        ppoc_variant: config.options.ppoc_variant,
        ppoc_baseline: config.options.ppoc_baseline,
    }
}

/// One recurrent minibatch: the rollout, its sample indices and the loss coefficients.
struct Minibatch<'a> {
    rollout: &'a Rollout,
    idx: &'a [usize],
    coefs: &'a LossCoefs,
}

/// `ppo-lstm`'s loss on the gathered minibatch, replayed through time from each sequence's
/// stored LSTM state.
fn sequence_loss(
    batch: &FlatBatch,
    sequences: &mut Sequences,
    engine: &mut Engine,
    agent: &mut Agent,
    config: &TrainConfig,
    mb: Minibatch<'_>,
) -> Result<FastLoss> {
    let steps = batch
        .to_minibatch(config.algo, &agent.spec.action_space, 1, agent.model.device())
        .context("minibatch")?;
    let seqs = sequences.batch(mb.rollout, mb.idx, steps)?;
    engine.evaluate_sequences(agent, &seqs, mb.coefs)
}

/// Counts a minibatch that was not stepped on; an error once [`MAX_NON_FINITE`] come in a row
/// (the parameters of the steps taken so far are written back into the agent first).
fn skip(run: &mut u64, engine: &mut Engine, agent: &mut Agent, skipped: &mut u64, norm: f64) -> Result<()> {
    *skipped += 1;
    *run += 1;
    if *run < MAX_NON_FINITE {
        return Ok(());
    }
    engine.end(agent)?;
    bail!(
        "training diverged: {run} minibatches in a row had a non-finite loss or gradient (last gradient norm \
         {norm}); the parameters are those from before them"
    );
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

#[cfg(test)]
mod tests {
    use super::*;
    use soap_common::acting::Collector;
    use soap_common::config::ConfigLayers;
    use soap_envs::{make_env, Environment};

    fn params(agent: &Agent) -> Vec<Vec<f32>> {
        let data = agent.varmap.data().lock().unwrap();
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        names
            .iter()
            .map(|n| data[*n].as_tensor().flatten_all().unwrap().to_vec1().unwrap())
            .collect()
    }

    /// A rollout whose rewards overflow the value loss to infinity is never stepped on: the
    /// parameters stay bit for bit, the minibatches are counted, and if it goes on the update
    /// fails with a clear error instead of broadcasting NaN weights.
    #[test]
    fn non_finite_minibatches_are_skipped_and_persistent_ones_stop_the_run() {
        let config = ConfigLayers::new().flag("env", "corridor-l3").build().unwrap();
        let env = make_env(&config.env).unwrap();
        let mut agent = Agent::new(&config, env.observation_space(), env.action_space(), None).unwrap();
        let mut collector = Collector::new(&config.env, 1, config.n_options(), 1).unwrap();
        let mut rollout = Rollout::new(collector.shape(config.ppo.n_steps));
        collector.collect(&agent.inference().unwrap(), &mut rollout).unwrap();
        let mut updater = Updater::new(1);
        let good = updater.update(&mut agent, &config, &rollout, 1.0).unwrap();
        assert_eq!(good.skipped, 0);
        assert!(good.grad_steps > 0);

        let mut poisoned = rollout.clone();
        poisoned.reward.iter_mut().for_each(|r| *r = f32::MAX);
        let before = params(&agent);
        let per_update = (config.ppo.n_epochs * rollout.shape.len().div_ceil(config.minibatch_size())) as u64;
        let mut skipped = 0;
        let err = loop {
            match updater.update(&mut agent, &config, &poisoned, 1.0) {
                Ok(s) => {
                    assert_eq!((s.skipped, s.grad_steps), (per_update, 0));
                    assert!(
                        s.losses.policy_loss.is_finite() && s.losses.value_loss.is_finite(),
                        "skipped minibatches are not logged"
                    );
                    skipped += s.skipped;
                }
                Err(e) => break e,
            }
        };
        assert_eq!(params(&agent), before, "no non-finite step was applied");
        assert!(skipped < MAX_NON_FINITE && skipped + per_update >= MAX_NON_FINITE);
        assert!(format!("{err:#}").contains("diverged"), "{err:#}");
        // A good rollout resets the count.
        let mut fresh = Updater::new(2);
        assert_eq!(fresh.update(&mut agent, &config, &rollout, 1.0).unwrap().skipped, 0);
    }
}
