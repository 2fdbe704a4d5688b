//! Weights on the wire: every parameter by name as safetensors bytes (ARCHITECTURE.md, "Weights and status"),
//! serialised
//! once per version and fanned out unchanged to every actor.
use soap_common::candle_core::{self, Device, Tensor};
use std::collections::HashMap;

/// Why weights could not be (de)serialised.
#[derive(Debug, thiserror::Error)]
pub enum WeightsError {
    /// safetensors rejected the tensors or the bytes.
    #[error("weights: {0}")]
    Safetensors(#[from] safetensors::SafeTensorError),
    /// candle could not read the bytes back.
    #[error("weights: {0}")]
    Candle(#[from] candle_core::Error),
}

/// Serialises named tensors (sorted by name so equal weights give equal bytes).
pub fn encode(tensors: &HashMap<String, Tensor>) -> Result<Vec<u8>, WeightsError> {
    let mut named: Vec<(&String, &Tensor)> = tensors.iter().collect();
    named.sort_by(|a, b| a.0.cmp(b.0));
    Ok(safetensors::tensor::serialize(named, None)?)
}

/// Reads tensors back (on the CPU).
pub fn decode(bytes: &[u8]) -> Result<HashMap<String, Tensor>, WeightsError> {
    Ok(candle_core::safetensors::load_buffer(bytes, &Device::Cpu)?)
}
