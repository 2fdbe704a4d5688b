//! [`SliceEnvs`]: the envs of one slice of the run, their collector and what was sent of them.
use crate::run_setup::RunSetup;
use anyhow::Result;
use soap_common::acting::Collector;
use soap_common::normalize::NormStats;
use soap_common::trajectory::Rollout;
use soap_proto::TrajectoryChunk;

/// The envs of one slice of the run and what this actor sent for them.
pub(crate) struct SliceEnvs {
    /// Global index of the slice's first env.
    pub(crate) first_env: usize,
    /// Envs in the slice.
    pub(crate) n_envs: usize,
    /// The slice's envs and acting state.
    pub(crate) collector: Collector,
    /// The chunk being collected.
    pub(crate) rollout: Rollout,
    /// What the last normaliser report covered: the next report is the data seen since.
    reported: Option<NormStats>,
    /// Version of the last chunk sent for this slice.
    last_sent: Option<u64>,
    /// Chunks sent on `last_sent` (async budget).
    sent_on_version: usize,
    /// Whether a chunk of frame stacks went as f32s (said once: it is 4k times bigger).
    warned_unframed: bool,
}

impl SliceEnvs {
    /// Fresh envs `first_env..first_env + n_envs`, seeded from the run seed and their global
    /// indices (as an in-process run seeds them).
    pub(crate) fn new(first_env: usize, n_envs: usize, run: &RunSetup) -> Result<Self> {
        let config = &run.config;
        let mut collector = Collector::slice(&config.env, first_env, n_envs, run.spec.n_options, config.seed)?;
        if config.ppo.normalize {
            collector = collector.normalized(config.ppo.gamma);
        }
        let reported = collector.normalizer().map(|_| NormStats::new(run.obs_dim));
        Ok(Self {
            first_env,
            n_envs,
            rollout: Rollout::new(collector.shape(run.chunk_steps)),
            collector,
            reported,
            last_sent: None,
            sent_on_version: 0,
            warned_unframed: false,
        })
    }

    /// Whether to collect a chunk for this slice with weights `version` now. Sync: one chunk
    /// per slice per version. Async: at most `per_version` chunks on one version (the
    /// learner's budget: the connected actors together fill about one update); more would
    /// only go stale.
    pub(crate) fn ready(&self, version: u64, sync: bool, per_version: usize) -> bool {
        match self.last_sent {
            None => true,
            Some(sent) if sync => version > sent,
            Some(sent) => version > sent || self.sent_on_version < per_version,
        }
    }

    /// Forgets what was sent: the next session counts afresh.
    pub(crate) fn forget_sent(&mut self) {
        self.last_sent = None;
        self.sent_on_version = 0;
    }

    /// Notes a chunk sent on `version`.
    pub(crate) fn sent(&mut self, version: u64) {
        self.sent_on_version = if self.last_sent == Some(version) {
            self.sent_on_version + 1
        } else {
            1
        };
        self.last_sent = Some(version);
    }

    /// The run's normalisation statistics replace ours; what we saw before is in them.
    pub(crate) fn install_normalizer(&mut self, global: &NormStats) {
        if let Some(norm) = self.collector.normalizer_mut() {
            if self.reported.is_some() && Some(global) != self.reported.as_ref() {
                global.install(norm);
                self.reported = Some(global.clone());
            }
        }
    }

    /// The chunk of the rollout just collected, with the normaliser report of its data.
    /// (Episodes are not reported: the learner sums them from the chunk's raw rewards or game
    /// scores, ending them at its done flags or game ends.)
    pub(crate) fn encode(&mut self, actor_id: u64, seq: u64, secret: prost::bytes::Bytes) -> TrajectoryChunk {
        let mut report = None;
        if let (Some(norm), Some(before)) = (self.collector.normalizer(), self.reported.as_mut()) {
            let now = NormStats::of(norm);
            report = now.since(before);
            *before = now;
        }
        let header = soap_proto::chunk::Header {
            actor_id,
            seq,
            first_env: self.first_env,
        };
        let chunk = soap_proto::chunk::encode(
            &self.rollout,
            header,
            secret,
            self.collector.last_raw_reward(),
            self.collector.last_game_over(),
            report.as_ref(),
        );
        if self.rollout.shape.frame_len().is_some() && chunk.frames.is_empty() && !self.warned_unframed {
            self.warned_unframed = true;
            tracing::warn!(
                "envs {}..: observations are not stacks of byte frames (normalised?), so chunks carry \
                 f32 stacks ({} bytes; the learner refuses chunks above --max-chunk-mib)",
                self.first_env,
                prost::Message::encoded_len(&chunk)
            );
        }
        chunk
    }
}
