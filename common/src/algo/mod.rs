//! One module per learning algorithm: what differs between SOAP, PPOEM, PPO, PPOC, DAC and
//! PPO-LSTM in the learner, behind the [`Algorithm`] trait, and [`of`], the registry from an
//! [`Algo`] id to its implementation: which candle and fast loss it trains with, and which
//! minibatch fields [`FlatBatch`] gathers for it at which widths, and which backward pass
//! ([`Backward`]) its targets come from. Each algorithm's folder holds its candle loss
//! (`loss.rs`); what the losses share is in [`crate::loss`], the fast path's kernels in
//! [`crate::fast::loss`].

use std::ops::Range;

use crate::config::Algo;
use crate::fast::batch::take_rows;
use crate::fast::loss::LossSums;
use crate::fast::{FastError, FlatBatch, Workspace};
use crate::loss::{LossCoefs, LossError, LossOutput, Minibatch};
use crate::model::OptionPolicy;
use crate::option_math::{Backward, Targets};

pub mod dac;
pub mod ppo;
pub mod ppo_lstm;
pub mod ppoc;
pub mod ppoem;
pub mod soap;

/// A candle loss of one flat minibatch (ARCHITECTURE.md, "Losses").
pub type CandleLossFn = fn(&OptionPolicy, &Minibatch, &LossCoefs) -> Result<LossOutput, LossError>;

/// A fast-path loss on the rows `rows` of a minibatch with the normalised advantages `adv` and
/// `n` options: its sums, with the output gradients left in the workspace (ARCHITECTURE.md,
/// "The fast learner").
pub type FastLossFn = fn(&mut Workspace, &FlatBatch, &[f32], Range<usize>, usize, &LossCoefs) -> LossSums;

/// When a minibatch carries z_{t−1}, the one-hot of the previous option ([`FlatBatch::prev_option`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PrevOption {
    /// Never.
    Never,
    /// When the targets recorded it (PPOC as the authors run it: the termination reads z_{t−1}).
    IfRecorded,
    /// Always.
    Always,
}

/// What the learner does differently for one algorithm.
pub trait Algorithm: Sync {
    /// The algorithm's id.
    fn id(&self) -> Algo;

    /// The backward pass over a rollout, and so which of its targets is the advantage;
    /// `state0_recorded` says whether the rollout carries each env's acting state before its
    /// first step (`Rollout::state0`).
    fn backward(&self, state0_recorded: bool) -> Backward;

    /// The candle loss of a flat minibatch; `None` when the algorithm does not train on flat
    /// minibatches (PPO-LSTM trains on sequences).
    fn candle_loss(&self) -> Option<CandleLossFn>;

    /// The fast-path loss for a model with `n_options` options, or why the fast path does not
    /// cover this algorithm (or this model); by default it does not (the algorithm trains on
    /// candle).
    fn fast_loss(&self, _n_options: usize) -> Result<FastLossFn, FastError> {
        Err(FastError::Algo(self.id()))
    }

    /// The per-sample shape of a minibatch's advantages [`FlatBatch::adv`] with `n` options; by
    /// default one advantage per option.
    fn adv_shape(&self, n: usize) -> Vec<usize> {
        vec![n]
    }

    /// The per-sample width of a minibatch's return targets [`FlatBatch::returns`].
    fn returns_width(&self, n: usize) -> usize {
        n
    }

    /// Whether a minibatch carries PPOEM's posterior J ([`FlatBatch::joint`]).
    fn gathers_joint(&self) -> bool {
        false
    }

    /// When a minibatch carries z_{t−1}.
    fn prev_option(&self) -> PrevOption {
        PrevOption::Never
    }

    /// Gathers the advantages and return targets of the samples `idx` into `adv` and `returns`
    /// (cleared first): by default the rows of [`Targets::adv`] and [`Targets::returns`].
    fn gather_targets(
        &self,
        targets: &Targets<f32>,
        idx: &[usize],
        n: usize,
        adv: &mut Vec<f32>,
        returns: &mut Vec<f32>,
    ) {
        take_rows(returns, &targets.returns, n, idx);
        take_rows(adv, targets.adv(), self.adv_shape(n).iter().product(), idx);
    }
}

/// The implementation of `algo` (the registry: one line per algorithm).
pub fn of(algo: Algo) -> &'static dyn Algorithm {
    match algo {
        Algo::Soap => &soap::Soap,
        Algo::Ppoem => &ppoem::Ppoem,
        Algo::Ppo => &ppo::Ppo,
        Algo::Ppoc => &ppoc::Ppoc,
        Algo::Dac => &dac::Dac,
        Algo::PpoLstm => &ppo_lstm::PpoLstm,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn registry_maps_each_id_to_its_algorithm() {
        for algo in Algo::ALL {
            assert_eq!(of(algo).id(), algo);
        }
    }
}
