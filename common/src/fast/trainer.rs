//! [`FastTrainer`]: the fast path's loss and gradient of one minibatch, and its global-norm
//! clipping, over the flat parameter buffer (ARCHITECTURE.md, "The fast learner"); the step is
//! the one [`crate::optim::Adam`]'s.
//!
//! Data parallelism: the minibatch is cut into `threads` contiguous slices, each evaluated with
//! its own [`Workspace`] and gradient buffer on a dedicated pool, and the gradients are summed
//! in slice order. The result depends on the thread count (float addition is not associative)
//! but on nothing else, so a seed and a thread count fix a run's parameters.

use std::ops::Range;
use std::time::Instant;

use super::batch::FlatBatch;
use super::loss::{normalize_into, LossSums};
use super::net::{NetPlan, Workspace};
use super::FastError;
use crate::algo::{self, FastLossFn};
use crate::config::Algo;
use crate::loss::{LossCoefs, LossStats};
use crate::model::{ActionKind, PolicySpec};
use crate::optim::{clip_grad_norm, FlatParams, NormSum};
use crate::timing::lap;

/// A minibatch's loss and the scalars logged per update (the fast path's [`crate::loss::LossOutput`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FastLoss {
    /// `L_pi + vf_coef·L_v − ent_coef·H`.
    pub loss: f32,
    /// The logged scalars of this minibatch.
    pub stats: LossStats<f32>,
}

/// One thread's share: its workspace, gradient buffer and sums.
#[derive(Debug, Default)]
struct Slot {
    ws: Workspace,
    grads: Vec<f32>,
    sums: LossSums,
    result: Option<Result<(), FastError>>,
    /// Seconds of this slice's forward pass with the loss, and of its backward pass.
    secs: (f64, f64),
}

/// The fast minibatch gradient over a model's flat parameters.
pub struct FastTrainer {
    spec: PolicySpec,
    plan: NetPlan,
    n_params: usize,
    pool: Option<rayon::ThreadPool>,
    threads: usize,
    slots: Vec<Slot>,
    adv: Vec<f32>,
    /// Parameter ranges with a gradient: (with the transition model, without it).
    ranges: (Vec<Range<usize>>, Vec<Range<usize>>),
    /// Ranges of the last [`FastTrainer::loss_and_grad`].
    active: Vec<Range<usize>>,
    /// Seconds of the last [`FastTrainer::loss_and_grad`]'s forward pass with the loss and of
    /// its backward pass, on the first slice.
    secs: (f64, f64),
}

impl std::fmt::Debug for FastTrainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FastTrainer").field("threads", &self.threads).finish()
    }
}

impl FastTrainer {
    /// A trainer over parameters laid out as `params` (built for `spec`) using `threads`
    /// threads (≥ 1).
    pub fn new(spec: &PolicySpec, params: &FlatParams, threads: usize) -> Result<Self, FastError> {
        let plan = NetPlan::new(spec, params)?;
        let threads = threads.max(1);
        let pool = if threads > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("learner-{i}"))
                    .build()
                    .map_err(|e| FastError::Threads {
                        threads,
                        reason: e.to_string(),
                    })?,
            )
        } else {
            None
        };
        let ranges = (plan.grad_ranges(params, true), plan.grad_ranges(params, false));
        let slots = (0..threads)
            .map(|_| Slot {
                grads: vec![0.0; params.len()],
                ..Slot::default()
            })
            .collect();
        Ok(Self {
            spec: spec.clone(),
            plan,
            n_params: params.len(),
            pool,
            threads,
            slots,
            adv: Vec::new(),
            ranges,
            active: Vec::new(),
            secs: (0.0, 0.0),
        })
    }

    /// Threads the minibatch is split over.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// The layer plan (sizes, multiply-add counts).
    pub fn plan(&self) -> &NetPlan {
        &self.plan
    }

    /// The summed gradient of the last [`FastTrainer::loss_and_grad`] (parameters without a
    /// gradient for that loss hold stale values; see [`FastTrainer::active`]).
    pub fn grads(&self) -> &[f32] {
        &self.slots[0].grads
    }

    /// Seconds of the last [`FastTrainer::loss_and_grad`]'s forward pass with the loss and of
    /// its backward pass, on the first thread's slice (the slices are equal, so the others took
    /// about as long).
    pub fn slice_secs(&self) -> (f64, f64) {
        self.secs
    }

    /// The parameter ranges the last loss has gradients for.
    pub fn active(&self) -> &[Range<usize>] {
        &self.active
    }

    /// The loss of `algo` on `mb` at the flat parameters `params` and its gradient (kept for
    /// [`FastTrainer::clip`] and the optimiser's step: [`FastTrainer::grads`]).
    pub fn loss_and_grad(
        &mut self,
        params: &[f32],
        algo: Algo,
        mb: &FlatBatch,
        c: &LossCoefs,
    ) -> Result<FastLoss, FastError> {
        let loss = self.admit(params, algo, mb)?;
        let n = self.plan.n_options();
        let with_transition = algo.uses_transition();
        normalize_into(&mb.adv, c.norm_adv, &mut self.adv);
        let b = mb.len;
        let used = self.threads.min(b);
        let (plan, adv) = (&self.plan, &self.adv);
        let (raw_obs, raw_act) = (self.spec.raw_obs_dim(), self.spec.raw_action_dim());
        let work = |slot: &mut Slot, rows: Range<usize>| {
            let run = || -> Result<(), FastError> {
                let ws = &mut slot.ws;
                let obs = &mb.obs[rows.start * raw_obs..rows.end * raw_obs];
                let actions = &mb.actions[rows.start * raw_act..rows.end * raw_act];
                let mut clock = Instant::now();
                plan.forward(params, ws, obs, actions, with_transition)?;
                slot.sums = loss(ws, mb, adv, rows, n, c);
                let forward = lap(&mut clock);
                plan.backward(params, &mut slot.grads, ws, obs, with_transition);
                slot.secs = (forward, lap(&mut clock));
                Ok(())
            };
            slot.result = Some(run());
        };
        let slice = |t: usize| t * b / used..(t + 1) * b / used;
        match &self.pool {
            Some(pool) if used > 1 => pool.scope(|s| {
                for (t, slot) in self.slots[..used].iter_mut().enumerate() {
                    let work = &work;
                    s.spawn(move |_| work(slot, slice(t)));
                }
            }),
            _ => work(&mut self.slots[0], 0..b),
        }
        let mut sums = LossSums::default();
        for slot in &mut self.slots[..used] {
            slot.result.take().unwrap_or(Ok(()))?;
            sums.add(&slot.sums);
        }
        self.active = if with_transition {
            self.ranges.0.clone()
        } else {
            self.ranges.1.clone()
        };
        let (first, rest) = self.slots.split_at_mut(1);
        for slot in &rest[..used - 1] {
            for r in &self.active {
                let (sum, part) = (&mut first[0].grads[r.clone()], &slot.grads[r.clone()]);
                sum.iter_mut().zip(part).for_each(|(a, g)| *a += g);
            }
        }
        self.secs = first[0].secs;
        let bf = b as f64;
        let policy_loss = -sums.surrogate / bf;
        let value_loss = sums.value / bf;
        let entropy = sums.entropy / (bf * n as f64);
        Ok(FastLoss {
            loss: (policy_loss + c.vf_coef * value_loss - c.ent_coef * entropy) as f32,
            stats: LossStats {
                policy_loss: policy_loss as f32,
                value_loss: value_loss as f32,
                entropy: entropy as f32,
                approx_kl: (sums.kl / bf) as f32,
                clipfrac: (sums.clipped / bf) as f32,
            },
        })
    }

    /// Clips the last gradient to a global norm of `max_norm`; returns the norm before clipping.
    pub fn clip(&mut self, max_norm: f64) -> f64 {
        clip_grad_norm(&mut self.slots[0].grads, &self.active, max_norm, NormSum::Lanes)
    }

    /// `algo`'s fast loss; rejects an algorithm the fast path does not implement, parameters of
    /// another model, and a minibatch whose buffers do not fit the spec and `algo`.
    fn admit(&self, params: &[f32], algo: Algo, mb: &FlatBatch) -> Result<FastLossFn, FastError> {
        let loss = algo::of(algo).fast_loss(self.plan.n_options())?;
        if params.len() != self.n_params {
            return Err(FastError::Params {
                got: params.len(),
                expected: self.n_params,
            });
        }
        self.check(algo, mb)?;
        Ok(loss)
    }

    /// Rejects a minibatch whose buffers do not fit the spec and `algo`.
    fn check(&self, algo: Algo, mb: &FlatBatch) -> Result<(), FastError> {
        let b = mb.len;
        if b == 0 {
            return Err(FastError::Empty);
        }
        let n = self.spec.n_options;
        let rule = algo::of(algo);
        let adv = rule.adv_shape(n).iter().product();
        let joint = if rule.gathers_joint() { n * n } else { 0 };
        let act = match self.spec.action_kind() {
            ActionKind::Discrete(_) => 1,
            ActionKind::Continuous(d) => d,
        };
        for (field, got, width) in [
            ("obs", mb.obs.len(), self.spec.raw_obs_dim()),
            ("actions", mb.actions.len(), act),
            ("zeta", mb.zeta.len(), n),
            ("alpha", mb.alpha.len(), 1),
            ("log_pi_old", mb.log_pi_old.len(), n),
            ("psi_old", mb.psi_old.len(), n * n),
            ("returns", mb.returns.len(), rule.returns_width(n)),
            ("adv", mb.adv.len(), adv),
            ("joint", mb.joint.len(), joint),
        ] {
            if got != b * width {
                return Err(FastError::Batch {
                    field,
                    got,
                    expected: b * width,
                });
            }
        }
        Ok(())
    }
}
