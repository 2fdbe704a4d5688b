//! Acting in lanes (ARCHITECTURE.md, "Acting in lanes"): a collector's envs split into
//! contiguous groups, each collected on a thread of its own, then joined into the one rollout.
//!
//! Every env has its own sampling RNG and acting memory, and batched inference gives a row
//! the same bits whatever batch it is in, so the lanes' rollouts side by side are exactly the
//! rollout one collector would have recorded (the property that lets K actors hold slices of
//! a run's envs). What lanes buy is overlap: native envs step in parallel outright, and bridged
//! envs too when each lane's live in an env host process of their own (`soap_envs::gym::host`);
//! in the learner's own interpreter a bridged env's step holds its lock, but the policy's
//! forward pass does not, so one lane's network runs while another lane's envs step (the bridge
//! makes one call at a time).
use super::collector::{ActingError, Collector};
use crate::model::InferenceNet;
use crate::trajectory::Rollout;
use soap_envs::vec_env::part_start;

/// The lanes' own rollouts, kept between rollouts so their buffers are reused.
#[derive(Debug, Default)]
pub struct Lanes {
    count: usize,
    rollouts: Vec<Rollout>,
}

impl Lanes {
    /// Up to `count` lanes (at most one per env; 0 or 1: the collector acts alone).
    pub fn new(count: usize) -> Self {
        Self {
            count,
            rollouts: Vec::new(),
        }
    }

    /// How many lanes `collector` is collected in: one when it normalises observations (the
    /// normaliser's statistics are updated with every env at every step).
    pub fn used(&self, collector: &Collector) -> usize {
        if collector.normalizer().is_some() {
            1
        } else {
            self.count.clamp(1, collector.num_envs())
        }
    }

    /// [`Collector::collect`] of `collector` into `rollout`, its envs stepped in
    /// [`Lanes::used`] lanes at once. The collector ends as if it had collected alone, an
    /// error included (the first lane's by env order).
    pub fn collect(
        &mut self,
        collector: &mut Collector,
        policy: &InferenceNet,
        rollout: &mut Rollout,
    ) -> Result<(), ActingError> {
        let lanes = self.used(collector);
        if lanes == 1 {
            return collector.collect(policy, rollout);
        }
        let n_envs = collector.num_envs();
        let stats = collector.stats().clone();
        // Lane l holds envs l·E/L .. (l+1)·E/L; the tails are split off from the end.
        let mut tails: Vec<Collector> = (1..lanes)
            .rev()
            .map(|l| collector.split_off(part_start(l, n_envs, lanes)))
            .collect();
        tails.reverse();
        let n_steps = rollout.shape.n_steps;
        self.rollouts.truncate(lanes);
        for (l, lane) in std::iter::once(&*collector).chain(&tails).enumerate() {
            let shape = lane.shape(n_steps);
            match self.rollouts.get_mut(l) {
                Some(r) if (r.shape.n_envs, r.shape.n_steps) == (shape.n_envs, shape.n_steps) => {}
                Some(r) => *r = Rollout::new(shape),
                None => self.rollouts.push(Rollout::new(shape)),
            }
            self.rollouts[l].version = rollout.version;
        }
        let (first, rest) = self.rollouts.split_at_mut(1);
        let results: Vec<Result<(), ActingError>> = std::thread::scope(|s| {
            let handles: Vec<_> = (tails.iter_mut().zip(rest))
                .map(|(tail, r)| s.spawn(move || tail.collect(policy, r)))
                .collect();
            let own = collector.collect(policy, &mut first[0]);
            std::iter::once(own)
                .chain(
                    handles
                        .into_iter()
                        .map(|h| h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))),
                )
                .collect()
        });
        rollout.concat_from(&self.rollouts);
        collector.rejoin(tails, rollout, stats);
        results.into_iter().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::candle_nn::VarMap;
    use crate::model::{OptionCritic, OptionPolicy, PolicySpec};
    use soap_envs::{make_env, Environment};

    fn policy(env_id: &str, n: usize, edit: impl FnOnce(&mut PolicySpec)) -> InferenceNet {
        let env = make_env(env_id).unwrap();
        let mut spec = PolicySpec::new(n, env.observation_space(), env.action_space());
        edit(&mut spec);
        let varmap = VarMap::new();
        OptionPolicy::new(&spec, &varmap, 7).unwrap();
        InferenceNet::from_varmap(&spec, &varmap).unwrap()
    }

    /// An env, its option count and how the spec differs from SOAP's.
    type Case = (&'static str, usize, fn(&mut PolicySpec));

    /// Collecting in lanes leaves everything as one collector would: the rollouts, the
    /// finished episodes in step-then-env order, the statistics and the whole checkpointed
    /// state, for ζ, sampled options and LSTM states, with lanes of unequal sizes.
    #[test]
    fn lanes_collect_what_one_collector_does() {
        let cases: [Case; 4] = [
            ("corridor-l4", 3, |_| {}),
            ("CartPole-v1", 2, |_| {}),
            ("corridor-l4", 3, |s| {
                s.with_transition = false;
                s.option_critic = Some(OptionCritic::Dac);
            }),
            ("corridor-l4", 1, |s| {
                s.with_transition = false;
                s.lstm_hidden_size = 8;
            }),
        ];
        for (env_id, n, edit) in cases {
            let net = policy(env_id, n, edit);
            let mut alone = Collector::new(env_id, 5, n, 11).unwrap();
            let mut laned = alone.clone();
            let mut lanes = Lanes::new(3);
            assert_eq!(lanes.used(&laned), 3);
            // 7 steps: episodes cross rollout ends; CartPole's end at varied steps.
            let t_len = if env_id == "CartPole-v1" { 60 } else { 7 };
            let mut want = Rollout::new(alone.shape(t_len));
            let mut got = Rollout::new(laned.shape(t_len));
            let mut episodes = 0;
            for round in 0..4 {
                alone.collect(&net, &mut want).unwrap();
                lanes.collect(&mut laned, &net, &mut got).unwrap();
                assert_eq!(got, want, "{env_id} round {round}");
                assert_eq!(laned.last_episodes(), alone.last_episodes(), "{env_id} round {round}");
                assert_eq!(laned.stats(), alone.stats());
                assert_eq!(laned.env_steps(), alone.env_steps());
                assert_eq!(
                    serde_json::to_string(&laned).unwrap(),
                    serde_json::to_string(&alone).unwrap()
                );
                episodes += alone.last_episodes().len();
            }
            assert!(episodes > 5, "{env_id}: episodes end inside the rollouts");
        }
    }

    /// A normalising collector keeps to one lane; otherwise there is at most one lane per env.
    #[test]
    fn one_lane_when_normalising() {
        let c = Collector::new("CartPole-v1", 4, 1, 3).unwrap().normalized(0.99);
        assert_eq!(Lanes::new(2).used(&c), 1);
        assert_eq!(Lanes::new(8).used(&Collector::new("CartPole-v1", 4, 1, 3).unwrap()), 4);
        assert_eq!(Lanes::new(0).used(&Collector::new("CartPole-v1", 4, 1, 3).unwrap()), 1);
    }
}
