//! [`TrajectoryChunk`] ↔ [`Rollout`]: an actor's rollout of its env slice on the wire.
//!
//! The layouts are the same (env-major, DESIGN §3), so each field is one copy. Flags travel as
//! one byte per step. Decoding assumes a chunk that passed the learner's validation.
use crate::{Episode, TrajectoryChunk};
use soap_common::env::EpisodeInfo;
use soap_common::trajectory::{Rollout, RolloutShape};

/// Encodes `rollout` (envs `first_env..` of the run) with the episodes it finished; the
/// sender sets `secret`.
pub fn encode(
    rollout: &Rollout,
    actor_id: u64,
    seq: u64,
    first_env: usize,
    episodes: &[EpisodeInfo],
) -> TrajectoryChunk {
    let flags = |v: &[bool]| v.iter().map(|&b| b as u8).collect::<Vec<u8>>().into();
    TrajectoryChunk {
        actor_id,
        seq,
        version: rollout.version,
        first_env: first_env as u32,
        n_envs: rollout.shape.n_envs as u32,
        n_steps: rollout.shape.n_steps as u32,
        obs: rollout.obs.clone(),
        actions: rollout.actions.clone(),
        reward: rollout.reward.clone(),
        terminated: flags(&rollout.terminated),
        truncated: flags(&rollout.truncated),
        zeta: rollout.zeta.clone(),
        log_pi: rollout.log_pi.clone(),
        psi: rollout.psi.clone(),
        value: rollout.value.clone(),
        value_next: rollout.value_next.clone(),
        episodes: episodes
            .iter()
            .map(|e| Episode {
                env_index: e.env_index as u32,
                ret: e.ret,
                len: e.len,
            })
            .collect(),
        normalizer_report: Default::default(),
        secret: Default::default(),
    }
}

/// The rollout a validated chunk carries (shape from the run's spec and the chunk's sizes).
pub fn decode(chunk: TrajectoryChunk, n_options: usize, obs_dim: usize, act_dim: usize) -> Rollout {
    let shape = RolloutShape {
        n_envs: chunk.n_envs as usize,
        n_steps: chunk.n_steps as usize,
        n_options,
        obs_dim,
        act_dim,
    };
    let flags = |v: &[u8]| v.iter().map(|&b| b != 0).collect::<Vec<bool>>();
    let terminated = flags(&chunk.terminated);
    let truncated = flags(&chunk.truncated);
    let done = terminated.iter().zip(&truncated).map(|(&a, &b)| a || b).collect();
    Rollout {
        shape,
        obs: chunk.obs,
        actions: chunk.actions,
        reward: chunk.reward,
        terminated,
        truncated,
        done,
        zeta: chunk.zeta,
        log_pi: chunk.log_pi,
        psi: chunk.psi,
        value: chunk.value,
        value_next: chunk.value_next,
        version: chunk.version,
    }
}

/// The chunk's finished episodes.
pub fn episodes(chunk: &TrajectoryChunk) -> Vec<EpisodeInfo> {
    chunk
        .episodes
        .iter()
        .map(|e| EpisodeInfo {
            env_index: e.env_index as usize,
            ret: e.ret,
            len: e.len,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_keeps_every_field() {
        let shape = RolloutShape {
            n_envs: 2,
            n_steps: 3,
            n_options: 2,
            obs_dim: 4,
            act_dim: 1,
        };
        let mut r = Rollout::new(shape);
        for (i, x) in r.obs.iter_mut().enumerate() {
            *x = i as f32 * 0.5;
        }
        r.terminated[2] = true;
        r.truncated[4] = true;
        r.done[2] = true;
        r.done[4] = true;
        r.psi.iter_mut().for_each(|p| *p = 0.5);
        r.version = 7;
        let eps = [EpisodeInfo {
            env_index: 5,
            ret: 1.5,
            len: 3,
        }];
        let chunk = encode(&r, 1, 2, 4, &eps);
        assert_eq!(episodes(&chunk), eps);
        assert_eq!(decode(chunk, 2, 4, 1), r);
    }
}
