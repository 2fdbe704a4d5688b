//! The actor's side of the chunk codec: a [`Rollout`] and its header into a
//! [`TrajectoryChunk`], with nothing patched afterwards.

use super::{frames, Header};
use crate::norm;
use crate::TrajectoryChunk;
use soap_common::normalize::NormStats;
use soap_common::trajectory::Rollout;

/// Encodes `rollout` (envs `header.first_env..` of the run). `raw_reward` is given when the
/// rollout's rewards are not what returns are summed from (game scores, or raw rewards when
/// they are normalised, with the normaliser's report of the data seen since the last one);
/// `game_over` when the env reports games. Frame-stacked observations go as bytes, each frame
/// once, when they are stacks of bytes that follow the stacking relation ([`frames::pack`]),
/// else as f32s.
pub fn encode(
    rollout: &Rollout,
    header: Header,
    secret: prost::bytes::Bytes,
    raw_reward: Option<&[f32]>,
    game_over: Option<&[bool]>,
    normalizer_report: Option<&NormStats>,
) -> TrajectoryChunk {
    let flags = |v: &[bool]| v.iter().map(|&b| b as u8).collect::<Vec<u8>>();
    let frames = frames::pack(rollout);
    TrajectoryChunk {
        actor_id: header.actor_id,
        seq: header.seq,
        version: rollout.version,
        first_env: header.first_env as u32,
        n_envs: rollout.shape.n_envs as u32,
        n_steps: rollout.shape.n_steps as u32,
        obs: match frames {
            Some(_) => Vec::new(),
            None => rollout.obs.clone(),
        },
        frames: frames.unwrap_or_default().into(),
        game_over: game_over.map(flags).unwrap_or_default().into(),
        actions: rollout.actions.clone(),
        reward: rollout.reward.clone(),
        terminated: flags(&rollout.terminated).into(),
        truncated: flags(&rollout.truncated).into(),
        zeta: rollout.zeta.clone(),
        log_pi: rollout.log_pi.clone(),
        psi: rollout.psi.clone(),
        value: rollout.value.clone(),
        value_next: rollout.value_next.clone(),
        normalizer_report: normalizer_report.map(norm::to_wire),
        raw_reward: raw_reward.map(<[f32]>::to_vec).unwrap_or_default(),
        state0: rollout.state0.clone(),
        secret,
    }
}
