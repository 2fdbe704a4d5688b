//! Pictures of an env's current state, for videos of evaluated episodes (`learner eval
//! --video`): an RGB [`Frame`] from gymnasium's `rgb_array` render mode for `gym:` envs, and
//! drawn here for the native CartPole (as gymnasium draws it) and the corridor (a strip of
//! cells; an episode's strips stack into one picture).
mod cartpole;
mod corridor;

pub use cartpole::cartpole_frame;
pub use corridor::corridor_frame;

/// One RGB picture, rows top to bottom, 3 bytes a pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Frame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height × width × 3` bytes.
    pub rgb: Vec<u8>,
    /// Whether an episode's frames are best shown stacked into one still picture (the
    /// corridor's strips) rather than played as a video.
    pub strip: bool,
}

impl Frame {
    /// A white frame of `width × height`.
    pub fn blank(width: usize, height: usize, strip: bool) -> Self {
        Frame {
            width,
            height,
            rgb: vec![255; width * height * 3],
            strip,
        }
    }
}
