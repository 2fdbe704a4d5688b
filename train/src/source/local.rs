//! In-process acting: the learner steps `n_envs` environments itself between updates.
//!
//! Per iteration: collect `n_steps × n_envs` steps with the current weights, in as many lanes
//! as `--acting-lanes` asks ([`Lanes`]: the same rollout, with the envs of each lane stepped on
//! a thread of its own), then the loop updates. The collector (envs, ζ, sampling RNGs,
//! VecNormalize) is checkpointed whole, so a resumed run continues bit for bit.
use super::{Collected, RolloutSource};
use crate::agent::Agent;
use crate::checkpoint::SourceState;
use anyhow::{Context, Result};
use soap_common::acting::{Collector, Lanes};
use soap_common::config::TrainConfig;
use soap_common::model::InferenceNet;
use soap_common::timing::PhaseTimes;
use soap_common::trajectory::Rollout;

/// The learner's own collector and the policy it acts with.
pub struct InProcess {
    collector: Collector,
    lanes: Lanes,
    rollout: Rollout,
    policy: InferenceNet,
    version: u64,
}

impl InProcess {
    /// A fresh collector for `config`, or the one a checkpoint kept, acting in up to `lanes`
    /// lanes; acting starts with the weights of `agent` at `version`.
    pub fn new(
        config: &TrainConfig,
        resumed: Option<Collector>,
        lanes: usize,
        agent: &Agent,
        version: u64,
    ) -> Result<Self> {
        let mut collector = match resumed {
            Some(c) => c,
            None => {
                let c = Collector::new(&config.env, config.ppo.n_envs, config.n_options(), config.seed)?;
                if config.ppo.normalize {
                    c.normalized(config.ppo.gamma)
                } else {
                    c
                }
            }
        };
        // The loop reports where in-process acting spends its time (summary.json's `time`).
        collector.measure_phases();
        let rollout = Rollout::new(collector.shape(config.ppo.n_steps));
        Ok(Self {
            collector,
            lanes: Lanes::new(lanes),
            rollout,
            policy: agent.inference()?,
            version,
        })
    }
}

impl RolloutSource for InProcess {
    fn next(&mut self) -> Result<Option<Collected<'_>>> {
        self.rollout.version = self.version;
        self.lanes
            .collect(&mut self.collector, &self.policy, &mut self.rollout)
            .context("acting")?;
        Ok(Some(Collected {
            rollout: &self.rollout,
            episodes: self.collector.last_episodes(),
        }))
    }

    fn publish(&mut self, agent: &Agent, version: u64) -> Result<()> {
        self.policy = agent.inference()?;
        self.version = version;
        Ok(())
    }

    fn take_times(&mut self) -> PhaseTimes {
        self.collector.take_times()
    }

    fn state(&self) -> SourceState {
        SourceState::InProcess {
            collector: Box::new(self.collector.clone()),
        }
    }

    fn close(&mut self, _agent: &Agent, _version: u64, _finished: bool) {}
}
