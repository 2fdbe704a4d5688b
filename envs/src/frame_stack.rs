//! [`FrameStack`]: the last k frames of an env as one observation, with SB3 `VecFrameStack`
//! semantics (channel-first: `[k][frame]`, oldest first).
//!
//! A reset clears the stack to zeros and puts the new frame in the last slot; a step shifts
//! every frame one slot towards the front (the oldest drops out) and puts the new frame last.
//! The vector env auto-resets through `reset`, so the final observation of a done step is the
//! stack that includes the terminal frame, and the next observation starts from zeros, exactly
//! what SB3 hands a learner (the terminal stack in `terminal_observation`).
use serde::{Deserialize, Serialize};

use super::error::EnvError;
use super::exact_float;

/// `depth` frames of `frame_len` values each, oldest first.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FrameStack {
    depth: usize,
    frame_len: usize,
    /// depth × frame_len, the frame in slot i at `i * frame_len..`.
    #[serde(with = "exact_float::f32_vec")]
    frames: Vec<f32>,
}

impl FrameStack {
    /// An all-zero stack; `depth` and `frame_len` must be positive.
    pub fn new(depth: usize, frame_len: usize) -> Result<Self, EnvError> {
        if depth == 0 || frame_len == 0 {
            return Err(EnvError::InvalidParameter {
                reason: format!(
                    "a frame stack needs at least one frame of at least one value (got {depth} x {frame_len})"
                ),
            });
        }
        Ok(Self {
            depth,
            frame_len,
            frames: vec![0.0; depth * frame_len],
        })
    }

    /// How many frames one observation holds.
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// Values per frame.
    pub fn frame_len(&self) -> usize {
        self.frame_len
    }

    /// Values per stacked observation: depth × frame_len.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Never: both dimensions are positive.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// For a reset: zeros everywhere, and the last slot to write the episode's first frame into.
    pub fn restart(&mut self) -> &mut [f32] {
        self.frames.fill(0.0);
        self.last_slot()
    }

    /// For a step: every frame moved one slot towards the front, and the freed last slot to
    /// write the new frame into.
    pub fn shift(&mut self) -> &mut [f32] {
        self.frames.copy_within(self.frame_len.., 0);
        self.last_slot()
    }

    /// The stacked observation, oldest frame first.
    pub fn as_slice(&self) -> &[f32] {
        &self.frames
    }

    fn last_slot(&mut self) -> &mut [f32] {
        let start = (self.depth - 1) * self.frame_len;
        &mut self.frames[start..]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_zeros_then_steps_shift_oldest_out() {
        let mut stack = FrameStack::new(3, 2).unwrap();
        stack.restart().copy_from_slice(&[1.0, 1.5]);
        assert_eq!(stack.as_slice(), [0.0, 0.0, 0.0, 0.0, 1.0, 1.5]);
        stack.shift().copy_from_slice(&[2.0, 2.5]);
        assert_eq!(stack.as_slice(), [0.0, 0.0, 1.0, 1.5, 2.0, 2.5]);
        stack.shift().copy_from_slice(&[3.0, 3.5]);
        stack.shift().copy_from_slice(&[4.0, 4.5]);
        assert_eq!(stack.as_slice(), [2.0, 2.5, 3.0, 3.5, 4.0, 4.5]);
        // A reset forgets the previous episode entirely.
        stack.restart().copy_from_slice(&[5.0, 5.5]);
        assert_eq!(stack.as_slice(), [0.0, 0.0, 0.0, 0.0, 5.0, 5.5]);
        assert_eq!((stack.depth(), stack.frame_len(), stack.len()), (3, 2, 6));
    }

    #[test]
    fn depth_one_is_the_frame_itself_and_zero_sizes_are_errors() {
        let mut stack = FrameStack::new(1, 3).unwrap();
        stack.restart().copy_from_slice(&[1.0, 2.0, 3.0]);
        stack.shift().copy_from_slice(&[4.0, 5.0, 6.0]);
        assert_eq!(stack.as_slice(), [4.0, 5.0, 6.0]);
        assert!(FrameStack::new(0, 3).is_err());
        assert!(FrameStack::new(4, 0).is_err());
    }

    #[test]
    fn round_trips_through_serde_bit_for_bit() {
        let mut stack = FrameStack::new(2, 2).unwrap();
        stack.restart().copy_from_slice(&[0.1, f32::MIN_POSITIVE]);
        stack.shift().copy_from_slice(&[255.0, -0.0]);
        let back: FrameStack = serde_json::from_str(&serde_json::to_string(&stack).unwrap()).unwrap();
        let bits = |s: &FrameStack| s.as_slice().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&back), bits(&stack));
    }
}
