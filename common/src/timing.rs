//! Where a run's time goes ([`PhaseTimes`]): wall-clock seconds per phase of acting and
//! learning, read from a monotonic clock at phase boundaries (a few reads per env step and per
//! minibatch, so measuring costs nothing the figures would show). Each part of the run fills
//! its own phases; the training loop adds them up for summary.json.
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Seconds spent per phase.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    /// Getting each rollout: acting in-process (`env_s` + `policy_s` + recording), or, with
    /// actor processes, waiting for and assembling their chunks.
    pub acting_s: f64,
    /// In-process acting: stepping the environments.
    pub env_s: f64,
    /// In-process acting: the acting forward pass, the algorithm's acting memory (ζ, a
    /// committed option, an LSTM state) and sampling.
    pub policy_s: f64,
    /// The backward pass over each rollout (advantages and value targets).
    pub targets_s: f64,
    /// Gathering minibatches from the rollout and its targets.
    pub gather_s: f64,
    /// Minibatch forward passes with the loss. With the fast path on several threads, as
    /// measured on the first thread's slice (the slices are equal).
    pub forward_s: f64,
    /// Minibatch backward passes (candle autograd with its gradient gather, or the fast path's
    /// first slice).
    pub backward_s: f64,
    /// The fast path's other threads finishing and their gradients summed (0 on one thread and
    /// on candle).
    pub reduce_s: f64,
    /// Gradient clipping and the Adam step (with candle, writing its variables).
    pub optimizer_s: f64,
    /// Making each new weights version the one acting (serialising and broadcasting it, or
    /// rebuilding the in-process acting net).
    pub publish_s: f64,
    /// Progress rows, TensorBoard events and checkpoints.
    pub logging_s: f64,
}

impl PhaseTimes {
    /// Adds `other`'s seconds phase by phase.
    pub fn add(&mut self, other: &PhaseTimes) {
        let pairs = [
            (&mut self.acting_s, other.acting_s),
            (&mut self.env_s, other.env_s),
            (&mut self.policy_s, other.policy_s),
            (&mut self.targets_s, other.targets_s),
            (&mut self.gather_s, other.gather_s),
            (&mut self.forward_s, other.forward_s),
            (&mut self.backward_s, other.backward_s),
            (&mut self.reduce_s, other.reduce_s),
            (&mut self.optimizer_s, other.optimizer_s),
            (&mut self.publish_s, other.publish_s),
            (&mut self.logging_s, other.logging_s),
        ];
        for (sum, x) in pairs {
            *sum += x;
        }
    }
}

/// Seconds from `start` to now, and now (the start of the next phase).
pub fn lap(start: &mut Instant) -> f64 {
    let now = Instant::now();
    let secs = now.duration_since(*start).as_secs_f64();
    *start = now;
    secs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_add_one_by_one_and_laps_measure_the_time_between() {
        let mut a = PhaseTimes {
            env_s: 1.0,
            logging_s: 0.5,
            ..Default::default()
        };
        let b = PhaseTimes {
            env_s: 2.0,
            forward_s: 3.0,
            ..Default::default()
        };
        a.add(&b);
        assert_eq!((a.env_s, a.forward_s, a.logging_s, a.acting_s), (3.0, 3.0, 0.5, 0.0));
        let mut t = Instant::now();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let first = lap(&mut t);
        assert!(first >= 0.02, "{first}");
        assert!(lap(&mut t) < first, "the second lap starts where the first ended");
    }
}
