//! The learner's side of the chunk codec: a [`TrajectoryChunk`] validated while it is decoded
//! into a [`DecodedChunk`], or refused whole with the first problem.

use super::bounds::*;
use super::{frames, ChunkError, ChunkSpec, DecodedChunk, Expect, Header, NormReportError};
use crate::norm;
use crate::TrajectoryChunk;
use soap_common::normalize::{NormStats, RunningMeanStd};
use soap_common::trajectory::{Rollout, RolloutShape, F32_FIELDS};

/// Validates and decodes a chunk from a sender expected to hold `expect.envs`, while the
/// learner is at `expect.version`.
pub fn decode(chunk: TrajectoryChunk, spec: &ChunkSpec, expect: &Expect) -> Result<DecodedChunk, ChunkError> {
    check_routing(&chunk, spec, expect)?;
    let shape = spec.shape(expect.envs.len());
    let header = Header {
        actor_id: chunk.actor_id,
        seq: chunk.seq,
        first_env: expect.envs.start,
    };
    let terminated = flags("terminated", &chunk.terminated, shape.len())?;
    let truncated = flags("truncated", &chunk.truncated, shape.len())?;
    let done: Vec<bool> = terminated.iter().zip(&truncated).map(|(&a, &b)| a || b).collect();
    let obs = observations(chunk.obs, &chunk.frames, &done, &shape)?;
    let game_over = match spec.games {
        true => Some(game_over(&chunk.game_over, &done)?),
        false => {
            sized("game_over", chunk.game_over.len(), 0)?;
            None
        }
    };
    let raw_reward = match spec.normalize || spec.games {
        true => Some(chunk.raw_reward),
        false => {
            sized("raw_reward", chunk.raw_reward.len(), 0)?;
            None
        }
    };
    let report = chunk.normalizer_report;
    let rollout = Rollout {
        shape,
        obs,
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
        state0: chunk.state0,
    };
    for f in F32_FIELDS {
        sized(f.name, (f.get)(&rollout).len(), f.len(&rollout.shape))?;
    }
    check_state0(&rollout, spec)?;
    check_values(&rollout, spec)?;
    if let Some(raw) = &raw_reward {
        sized("raw_reward", raw.len(), rollout.shape.len())?;
        bounded("raw_reward", raw, -MAX_ABS_REWARD, MAX_ABS_REWARD)?;
    }
    let normalizer_report = match (spec.normalize, report) {
        (false, None) => None,
        (false, Some(_)) => return Err(NormReportError::Unexpected.into()),
        (true, None) => return Err(NormReportError::Missing.into()),
        (true, Some(r)) => Some(check_report(r, spec, &rollout)?),
    };
    Ok(DecodedChunk {
        header,
        rollout,
        raw_reward,
        game_over,
        normalizer_report,
    })
}

/// The chunk is for a version the learner has published, for exactly the envs its sender holds,
/// and of the run's chunk length.
fn check_routing(chunk: &TrajectoryChunk, spec: &ChunkSpec, expect: &Expect) -> Result<(), ChunkError> {
    if chunk.version > expect.version {
        return Err(ChunkError::FutureVersion {
            version: chunk.version,
            current: expect.version,
        });
    }
    if chunk.first_env as usize != expect.envs.start || chunk.n_envs as usize != expect.envs.len() {
        return Err(ChunkError::EnvRange {
            first_env: chunk.first_env as u64,
            n_envs: chunk.n_envs,
            want: expect.envs.clone(),
        });
    }
    sized("n_steps", chunk.n_steps as usize, spec.chunk_steps)
}

/// The observations as f32s: `obs` as sent (checked with the other f32 fields), or the frame
/// stacks unpacked from `frames`; never both.
fn observations(obs: Vec<f32>, frames: &[u8], done: &[bool], shape: &RolloutShape) -> Result<Vec<f32>, ChunkError> {
    match (frames.is_empty(), obs.is_empty()) {
        (true, _) => Ok(obs),
        (false, true) => frames::unpack(frames, done, shape),
        (false, false) => Err(ChunkError::ObsTwice {
            obs: obs.len(),
            frames: frames.len(),
        }),
    }
}

fn sized(field: &'static str, got: usize, want: usize) -> Result<(), ChunkError> {
    match got == want {
        true => Ok(()),
        false => Err(ChunkError::Shape { field, got, want }),
    }
}

/// One byte per step, each 0 or 1.
fn flags(field: &'static str, bytes: &[u8], steps: usize) -> Result<Vec<bool>, ChunkError> {
    sized(field, bytes.len(), steps)?;
    match bytes.iter().position(|&b| b > 1) {
        Some(index) => Err(ChunkError::Flags {
            field,
            index,
            value: bytes[index],
        }),
        None => Ok(bytes.iter().map(|&b| b == 1).collect()),
    }
}

/// One 0/1 byte per step, and a game ends only where an episode (a life) does.
fn game_over(bytes: &[u8], done: &[bool]) -> Result<Vec<bool>, ChunkError> {
    let game_over = flags("game_over", bytes, done.len())?;
    match game_over.iter().zip(done).position(|(&g, &d)| g && !d) {
        Some(index) => Err(ChunkError::GameOverWithoutDone { index }),
        None => Ok(game_over),
    }
}

/// Every value finite and within its field's bound; discrete actions are indices; ζ and Ψ
/// rows are distributions.
fn check_values(r: &Rollout, spec: &ChunkSpec) -> Result<(), ChunkError> {
    bounded("obs", &r.obs, -MAX_ABS_OBS, MAX_ABS_OBS)?;
    bounded("reward", &r.reward, -MAX_ABS_REWARD, MAX_ABS_REWARD)?;
    bounded("value", &r.value, -MAX_ABS_VALUE, MAX_ABS_VALUE)?;
    bounded("value_next", &r.value_next, -MAX_ABS_VALUE, MAX_ABS_VALUE)?;
    match spec.n_actions {
        Some(n_actions) => {
            if let Some(index) = r
                .actions
                .iter()
                .position(|&a| !(a >= 0.0 && a.fract() == 0.0 && (a as usize) < n_actions))
            {
                let value = r.actions[index];
                return Err(ChunkError::Action {
                    index,
                    value,
                    n_actions,
                });
            }
            bounded("log_pi", &r.log_pi, MIN_LOG_PI, MAX_LOG_PI_DISCRETE)?;
        }
        None => {
            bounded("actions", &r.actions, -MAX_ABS_ACTION, MAX_ABS_ACTION)?;
            bounded("log_pi", &r.log_pi, MIN_LOG_PI, MAX_LOG_PI_BOX)?;
        }
    }
    probabilities("zeta", &r.zeta, spec.n_options)?;
    probabilities("psi", &r.psi, spec.n_options)
}

/// `state0` has E×state_dim finite, bounded values (state_dim is the run's: 0 for algorithms
/// without acting state); for DAC each env's is a one-hot option or all zeros (an episode start).
fn check_state0(r: &Rollout, spec: &ChunkSpec) -> Result<(), ChunkError> {
    let d = r.shape.state_dim;
    if r.state0.len() != r.shape.n_envs * d {
        return Err(ChunkError::State0 {
            got: r.state0.len(),
            n_envs: r.shape.n_envs,
            state_dim: d,
        });
    }
    bounded("state0", &r.state0, -MAX_ABS_STATE, MAX_ABS_STATE)?;
    if spec.state_one_hot && d > 0 {
        for (env, row) in r.state0.chunks_exact(d).enumerate() {
            let ones = row.iter().filter(|&&x| x == 1.0).count();
            if ones > 1 || row.iter().any(|&x| x != 0.0 && x != 1.0) {
                return Err(ChunkError::StateOption {
                    env,
                    values: row.to_vec(),
                });
            }
        }
    }
    Ok(())
}

/// Finite and within [min, max].
fn bounded(field: &'static str, values: &[f32], min: f32, max: f32) -> Result<(), ChunkError> {
    let Some(index) = values.iter().position(|x| !(min..=max).contains(x)) else {
        return Ok(());
    };
    let value = values[index];
    Err(match value.is_finite() {
        false => ChunkError::NotFinite { field, index },
        true => ChunkError::OutOfRange {
            field,
            index,
            value,
            min,
            max,
        },
    })
}

/// Each consecutive `width` values are a distribution: within [0, 1] and summing to 1.
fn probabilities(field: &'static str, values: &[f32], width: usize) -> Result<(), ChunkError> {
    for (row, p) in values.chunks_exact(width).enumerate() {
        if let Some(k) = p.iter().position(|x| !(0.0..=1.0).contains(x)) {
            return Err(ChunkError::NotAProbability {
                field,
                index: row * width + k,
                value: p[k],
            });
        }
        let sum: f32 = p.iter().sum();
        if (sum - 1.0).abs() > SUM_TOL {
            return Err(ChunkError::RowSum { field, row, sum });
        }
    }
    Ok(())
}

/// A report of the moments of this chunk's data: the env's dimensions, finite, bounded, and
/// no more samples than the chunk's steps plus its envs' first resets.
fn check_report(msg: crate::NormStats, spec: &ChunkSpec, r: &Rollout) -> Result<NormStats, NormReportError> {
    let report = norm::from_wire(msg)?;
    let max_count = (r.shape.n_envs * (spec.chunk_steps + 1)) as f64;
    let parts: [(&str, &RunningMeanStd, usize, f64, f64); 2] = [
        (
            "obs",
            &report.obs,
            spec.obs_dim,
            MAX_REPORT_OBS_MEAN,
            MAX_REPORT_OBS_VAR,
        ),
        ("ret", &report.ret, 1, MAX_REPORT_RET_MEAN, MAX_REPORT_RET_VAR),
    ];
    for (part, rms, want, mean_bound, var_bound) in parts {
        if rms.dim() != want {
            return Err(NormReportError::Dim {
                part,
                got: rms.dim(),
                want,
            });
        }
        let count = rms.count();
        if !(count > 0.0 && count <= max_count) {
            return Err(NormReportError::Count {
                part,
                count,
                max: max_count,
            });
        }
        for (index, (&mean, &var)) in rms.mean().iter().zip(rms.var()).enumerate() {
            if !(mean.is_finite() && var.is_finite()) {
                return Err(NormReportError::NotFinite { part, index });
            }
            if mean.abs() > mean_bound {
                return Err(NormReportError::Mean {
                    part,
                    index,
                    value: mean,
                    bound: mean_bound,
                });
            }
            if !(0.0..=var_bound).contains(&var) {
                return Err(NormReportError::Var {
                    part,
                    index,
                    value: var,
                    bound: var_bound,
                });
            }
        }
    }
    Ok(report)
}
