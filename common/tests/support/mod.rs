//! Small tensor and sampling helpers shared by the integration tests of this crate
//! (`mod support;` in each); each test file uses a subset of them.
#![allow(dead_code)]

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use soap_common::candle_core::{Tensor, WithDType};

/// Every element of `t` as `T`, flattened.
pub fn flat<T: WithDType>(t: &Tensor) -> Vec<T> {
    t.to_dtype(T::DTYPE)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<T>()
        .unwrap()
}

/// Every element of `t` as f32, flattened.
pub fn v1(t: &Tensor) -> Vec<f32> {
    flat(t)
}

/// Every element of `t` as f64, flattened.
pub fn v64(t: &Tensor) -> Vec<f64> {
    flat(t)
}

/// `len` draws of N(0, scale²).
pub fn randn(rng: &mut ChaCha8Rng, len: usize, scale: f32) -> Vec<f32> {
    (0..len).map(|_| scale * rng.sample::<f32, _>(StandardNormal)).collect()
}
