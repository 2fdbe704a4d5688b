//! [`Acting`]: the acting loop of one session, newest weights → collect one chunk per env
//! slice → send, until training is over. New weights are installed by [`crate::install`].
use crate::failure::{fatal, lost, Failure};
use crate::heartbeat::Heartbeat;
use crate::kept::Kept;
use crate::link::Link;
use crate::run_setup::RunSetup;
use crate::slice_envs::SliceEnvs;
use anyhow::anyhow;
use soap_common::acting::Lanes;
use soap_common::model::InferenceNet;
use std::time::Duration;
use tokio::runtime::Runtime;

/// The acting loop's state within one session.
pub(crate) struct Acting {
    /// This actor's id in the run.
    pub(crate) actor_id: u64,
    /// The secret its chunks carry.
    pub(crate) secret: prost::bytes::Bytes,
    /// A synchronous run: one chunk per slice and version.
    pub(crate) sync: bool,
    /// Async budget: chunks per slice on one version.
    pub(crate) per_version: usize,
    /// The newest weights' version and network.
    pub(crate) policy: Option<(u64, InferenceNet)>,
    /// Sequence number of the next chunk.
    pub(crate) seq: u64,
    /// The lanes a slice's chunk is collected in.
    pub(crate) lanes: Lanes,
}

impl Acting {
    /// Collects and sends chunks until training is over or the link or heartbeat fails.
    pub(crate) fn act(
        &mut self,
        rt: &Runtime,
        run: &RunSetup,
        link: &mut Link,
        beat: &Heartbeat,
        kept: &mut Kept,
        envs: &mut Vec<SliceEnvs>,
    ) -> Result<(), Failure> {
        loop {
            if let Some(w) = link.latest_weights().map_err(|e| lost(e, beat))? {
                if w.finished {
                    return Ok(());
                }
                self.install(&w, run, envs)?;
            }
            if beat.is_finished() {
                return Ok(());
            }
            if let Some(e) = beat.failure() {
                return Err(lost(anyhow!(e), beat));
            }
            if let Some(slices) = beat.take_slices().filter(|_| self.sync) {
                crate::grant::check(&slices, run.chunk_steps, run.obs_dim).map_err(|e| fatal(anyhow!(e)))?;
                let current = std::mem::take(envs);
                *envs = kept.reconcile_from(current, &slices, run).map_err(fatal)?;
            }
            let Some((version, net)) = self.policy.as_ref() else {
                link.wait_weights(rt, Duration::from_millis(20));
                continue;
            };
            let version = *version;
            let Some(slice) = envs.iter_mut().find(|s| s.ready(version, self.sync, self.per_version)) else {
                link.wait_weights(rt, Duration::from_millis(20));
                continue;
            };
            slice.rollout.version = version;
            (self.lanes)
                .collect(&mut slice.collector, net, &mut slice.rollout)
                .map_err(fatal)?;
            let chunk = slice.encode(self.actor_id, self.seq, self.secret.clone());
            link.send(rt, chunk).map_err(|error| lost(error, beat))?;
            slice.sent(version);
            self.seq += 1;
        }
    }
}
