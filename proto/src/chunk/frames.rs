//! Frame-stacked observations on the wire, each frame once.
//!
//! An Atari observation is a stack of k uint8 frames (SB3's `VecFrameStack`, oldest first),
//! stored in a [`Rollout`] as f32 values 0..=255. Consecutive stacks share k − 1 frames, so
//! sending every stack as f32 repeats each frame k times at 4 bytes a value: 113 KB per step
//! for 4 × 84 × 84, where the one new frame is 7 KB. The stacking relation is
//!
//! ```text
//! stack_t = [0, …, 0, f_t]                  if t starts an episode (done_{t−1})
//! stack_t = stack_{t−1}[1..] ++ [f_t]       otherwise
//! ```
//!
//! so per env the wire holds the k frames of its first step (whose history lies in an earlier
//! chunk) and then only each later step's newest frame f_t; the receiver rebuilds the stacks
//! from those and the done flags. [`pack`] declines (returns `None`) a rollout that is not
//! such stacks of bytes, and the sender then sends f32 observations: whether the optimisation
//! applies never changes what the learner decodes.
//!
//! Whether a chunk's first step starts an episode depends on the previous chunk's last step,
//! which one chunk does not show, so its k frames are taken as sent (every value is a byte, in
//! range by construction); every later stack is implied by the relation.
use super::ChunkError;
use soap_common::trajectory::{Rollout, RolloutShape};

/// Bytes of a packed rollout of `shape` (per env: k frames, then one per later step), or
/// `None` when its observations are not frame stacks.
pub fn packed_len(shape: &RolloutShape) -> Option<usize> {
    let frame = shape.frame_len()?;
    let per_env = if shape.n_steps == 0 {
        0
    } else {
        shape.frame_stack + shape.n_steps - 1
    };
    Some(shape.n_envs * per_env * frame)
}

/// Each frame of `rollout`'s observations once, as bytes; `None` when its shape has no frame
/// stack, or when a value is not an exact integer in 0..=255 (e.g. normalised observations)
/// or a stack does not follow from the previous one and the done flags.
pub fn pack(rollout: &Rollout) -> Option<Vec<u8>> {
    let shape = &rollout.shape;
    let frame = shape.frame_len()?;
    let (obs_dim, t_len) = (shape.obs_dim, shape.n_steps);
    let history = obs_dim - frame;
    let mut out = Vec::with_capacity(packed_len(shape)?);
    for e in 0..shape.n_envs {
        for t in 0..t_len {
            let i = rollout.index(e, t);
            let stack = rollout.obs.get(i * obs_dim..(i + 1) * obs_dim)?;
            if t == 0 {
                push_bytes(&mut out, stack)?;
                continue;
            }
            let (older, newest) = stack.split_at(history);
            let follows = match *rollout.done.get(i - 1)? {
                true => older.iter().all(|x| x.to_bits() == 0),
                false => {
                    let prev = &rollout.obs[(i - 1) * obs_dim..i * obs_dim];
                    same_bits(older, &prev[frame..])
                }
            };
            if !follows {
                return None;
            }
            push_bytes(&mut out, newest)?;
        }
    }
    Some(out)
}

/// The f32 observations (E×T×obs_dim) that `frames` packs, given the chunk's done flags.
/// Refuses (rather than guesses) any length other than [`packed_len`] of `shape`, before
/// allocating anything, so a hostile chunk cannot make the learner allocate more than an
/// honest chunk of the run's shape.
pub fn unpack(frames: &[u8], done: &[bool], shape: &RolloutShape) -> Result<Vec<f32>, ChunkError> {
    let (Some(frame), Some(want)) = (shape.frame_len(), packed_len(shape)) else {
        return Err(ChunkError::Shape {
            field: "frames",
            got: frames.len(),
            want: 0,
        });
    };
    if frames.len() != want {
        return Err(ChunkError::Shape {
            field: "frames",
            got: frames.len(),
            want,
        });
    }
    if done.len() != shape.len() {
        return Err(ChunkError::Shape {
            field: "done",
            got: done.len(),
            want: shape.len(),
        });
    }
    let (obs_dim, t_len) = (shape.obs_dim, shape.n_steps);
    let history = obs_dim - frame;
    let mut obs = vec![0.0f32; shape.len() * obs_dim];
    let mut sent = frames.chunks_exact(frame);
    for e in 0..shape.n_envs {
        for t in 0..t_len {
            let i = e * t_len + t;
            let (before, rest) = obs.split_at_mut(i * obs_dim);
            let stack = &mut rest[..obs_dim];
            if t == 0 {
                for slot in stack.chunks_exact_mut(frame) {
                    widen(sent.next().unwrap_or_default(), slot);
                }
                continue;
            }
            if !done[i - 1] {
                // Zeros (already there) after a done; the previous stack's newest k − 1 frames
                // otherwise.
                stack[..history].copy_from_slice(&before[(i - 1) * obs_dim + frame..]);
            }
            widen(sent.next().unwrap_or_default(), &mut stack[history..]);
        }
    }
    Ok(obs)
}

/// Appends `values` as bytes; `None` at the first that is not exactly an integer 0..=255
/// (−0.0 included: it would come back as +0.0).
fn push_bytes(out: &mut Vec<u8>, values: &[f32]) -> Option<()> {
    for &x in values {
        let b = x as u8;
        if (b as f32).to_bits() != x.to_bits() {
            return None;
        }
        out.push(b);
    }
    Some(())
}

/// Bit-for-bit equality (so −0.0 ≠ +0.0 and the rebuilt stack is exactly the sent one).
fn same_bits(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// Bytes as the f32 values they stand for.
fn widen(bytes: &[u8], out: &mut [f32]) {
    for (o, &b) in out.iter_mut().zip(bytes) {
        *o = b as f32;
    }
}

#[cfg(test)]
mod tests;
