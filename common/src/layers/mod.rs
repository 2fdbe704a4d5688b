//! The f32 layers of the option policy network, one definition for both plain-f32 paths: the
//! acting mirror ([`crate::model::InferenceNet`]) and the fast learner ([`crate::fast::NetPlan`]).
//! A [`Linear`] layer is its shape and where its weight and bias lie in a flat buffer; a
//! [`Trunk`] is a sequence of them under one activation. Each has two kernels: one sample at a
//! time for acting ([`sample`], over [`ActingParams`]) and GEMM minibatch forward and backward
//! for training ([`minibatch`], over the flat parameter buffer).
//!
//! # Layout
//! - [`linear`]: [`Linear`], a layer's shape and place.
//! - [`trunk`]: [`Trunk`], `h_k = act(W_k·h_{k−1} + b_k)`, with both kernels' passes.
//! - [`conv`]: [`Conv`], one convolution of one sample as im2col + GEMM, and its backward.
//! - [`cnn`]: [`Cnn`], the NatureCNN features extractor over many rows, and its backward.
//! - [`sample`]: [`ActingParams`] (weights stored transposed) and the one-sample kernel.
//! - [`minibatch`]: the GEMM forward and backward with its bias-and-activation pass.
//! - [`gemm`]: bounds-checked strided matrix products.
//! - [`tanh`]: a tanh the compiler vectorises.
pub mod cnn;
pub mod conv;
pub mod gemm;
pub mod linear;
pub mod minibatch;
pub mod sample;
pub mod tanh;
pub mod trunk;

pub use cnn::{Cnn, CnnWork};
pub use conv::Conv;
pub use linear::Linear;
pub use minibatch::{Band, BandMut};
pub use sample::ActingParams;
pub use trunk::Trunk;
