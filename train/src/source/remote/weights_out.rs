//! The outbound leg of a distributed run: each weights version published to the `watch` channel
//! every gRPC subscriber and the shm bridge read, re-announced when the async budget changes.
use super::Actors;
use crate::agent::Agent;
use anyhow::Result;
use soap_common::normalize::NormStats;
use soap_proto::Weights;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Instant;

impl Actors {
    /// Publishes weights `version` of `agent` to every subscriber, with the async budget.
    pub(super) fn announce(&mut self, agent: &Agent, version: u64) -> Result<()> {
        self.version = version;
        self.published = Instant::now();
        self.shared.version.store(version, Ordering::SeqCst);
        let w = weights_message(agent, version, &self.normalizer, false, self.budget())?;
        self.shared.weights.send_replace(Arc::new(w));
        Ok(())
    }

    /// Announces the end of training with the final weights, so actors hear "finished" rather
    /// than a closed stream.
    pub(super) fn announce_finished(&mut self, agent: &Agent, version: u64) {
        match weights_message(agent, version, &self.normalizer, true, 0) {
            Ok(w) => {
                self.shared.weights.send_replace(Arc::new(w));
            }
            Err(e) => tracing::error!("cannot encode the final weights: {e:#}"),
        }
    }

    /// Actors came or went: re-announces this version with the new budget, so the others
    /// cover a lost actor's share instead of waiting for a version that needs it.
    pub(super) fn reannounce_budget(&mut self) {
        let chunk_budget = self.budget();
        if !self.opts.sync && chunk_budget != self.shared.weights.borrow().chunk_budget {
            let w = Weights {
                chunk_budget,
                ..Weights::clone(&self.shared.weights.borrow())
            };
            self.shared.weights.send_replace(Arc::new(w));
        }
    }

    /// The async chunk budget for the actors connected now (0 in sync mode).
    fn budget(&self) -> u32 {
        if self.opts.sync {
            0
        } else {
            let reg = self.shared.registry.lock().expect("registry lock");
            reg.chunk_budget(self.shared.config.ppo.n_envs, self.opts.budget_slack)
        }
    }
}

/// One weights version as actors receive it: parameters and the statistics to normalise with.
pub(super) fn weights_message(
    agent: &Agent,
    version: u64,
    normalizer: &Option<NormStats>,
    finished: bool,
    chunk_budget: u32,
) -> Result<Weights> {
    Ok(Weights {
        version,
        safetensors: agent.weights_bytes()?.into(),
        finished,
        normalizer: normalizer.as_ref().map(soap_proto::norm::to_wire),
        chunk_budget,
    })
}
