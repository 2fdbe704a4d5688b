//! The acting policy of a checkpoint as an ONNX graph (`learner export`), so a trained agent
//! runs wherever onnxruntime does: one step of the policy with its memory as an input and an
//! output, the observation normaliser folded in, sampling noise as inputs (zeros for the
//! deterministic policy). The inputs and outputs are listed in [`step`]; the graph's metadata
//! property [`SIGNATURE_KEY`] describes the spaces as JSON ([`Signature`]).
//!
//! Every operator is from the default ONNX domain at opset [`graph::OPSET`]; the weights are
//! the checkpoint's, read through the one description of the network, so the graph cannot
//! drift from the acting mirror (`soap_common::model::InferenceNet`) unnoticed: the export
//! test runs both over a recorded trajectory.
pub mod graph;
pub mod layers;
pub mod lstm;
pub mod option_critic;
pub mod step;
pub mod transition;

use candle_core::Tensor;
use serde::{Deserialize, Serialize};
use soap_common::model::{Features, ModelError, PolicySpec};
use soap_envs::Space;
use std::collections::HashMap;

/// The metadata key whose value is the [`Signature`] as JSON.
pub const SIGNATURE_KEY: &str = "soap_rl";

/// Why a policy cannot be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A tensor is missing or has the wrong shape.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The network has a part the graph does not cover.
    #[error("cannot export {0}")]
    Unsupported(String),
    /// The protobuf encoder failed.
    #[error("encoding the ONNX model: {0}")]
    Encode(#[from] protobuf::Error),
}

/// The frozen observation statistics of a normalised run.
#[derive(Clone, Debug)]
pub struct ObsStats {
    /// Running mean per component.
    pub mean: Vec<f64>,
    /// Running variance per component.
    pub var: Vec<f64>,
}

/// What a user of the graph needs besides its inputs and outputs: the run it came from and the
/// spaces, so an action can be clipped and a state initialised without the run directory.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Signature {
    /// The env id the run trained on.
    pub env: String,
    /// The algorithm (`soap`, `ppoem`, `ppo`, `ppoc`, `dac`, `ppo-lstm`).
    pub algo: String,
    /// Number of options n (1 for PPO and PPO-LSTM).
    pub n_options: usize,
    /// Width S of `state`.
    pub state_dim: usize,
    /// Whether the state is an LSTM's (PPO-LSTM) rather than an option distribution.
    pub recurrent: bool,
    /// Shape of one observation (`[1]` for a discrete one, its index).
    pub obs_shape: Vec<usize>,
    /// The number of discrete actions, or none for continuous actions.
    pub discrete_actions: Option<usize>,
    /// Lower bounds of a continuous action (empty for discrete actions).
    pub action_low: Vec<f32>,
    /// Upper bounds of a continuous action.
    pub action_high: Vec<f32>,
    /// Whether the graph normalises observations with the run's frozen statistics.
    pub normalized: bool,
    /// The run's `[gym]` section (make kwargs, Atari preprocessing, frame stack) for a `gym:`
    /// id, so a Python user builds the env the policy was trained on; null otherwise.
    pub gym: serde_json::Value,
}

/// Whether `spec`'s memory is an LSTM's (PPO-LSTM) rather than an option distribution.
pub(crate) fn is_recurrent(spec: &PolicySpec) -> bool {
    spec.lstm_hidden_size > 0
}

/// Width S of the graph's `state`: the LSTM states, or one entry per option.
pub(crate) fn state_width(spec: &PolicySpec) -> usize {
    if is_recurrent(spec) {
        spec.state_dim()
    } else {
        spec.n_options
    }
}

/// Shape of one observation as the graph takes it: `[C, H, W]` frames, or the flat raw values.
pub(crate) fn obs_shape(spec: &PolicySpec) -> Vec<usize> {
    match spec.features {
        Features::NatureCnn { shape } => shape.to_vec(),
        Features::Flatten => vec![spec.raw_obs_dim()],
    }
}

impl Signature {
    /// The signature of `spec`'s graph for a run of `algo` on `env`.
    pub fn of(spec: &PolicySpec, env: &str, algo: &str, normalized: bool) -> Self {
        let (discrete_actions, action_low, action_high) = match &spec.action_space {
            Space::Discrete(a) => (Some(*a), Vec::new(), Vec::new()),
            Space::Box { low, high } => (None, low.clone(), high.clone()),
        };
        Signature {
            env: env.into(),
            algo: algo.into(),
            n_options: spec.n_options,
            state_dim: state_width(spec),
            recurrent: is_recurrent(spec),
            obs_shape: obs_shape(spec),
            discrete_actions,
            action_low,
            action_high,
            normalized,
            gym: serde_json::Value::Null,
        }
    }
}

/// The ONNX model (serialised) of `spec`'s acting step with the checkpoint tensors `params`,
/// normalising observations with `norm` when given.
pub fn export(
    spec: &PolicySpec,
    params: &HashMap<String, Tensor>,
    norm: Option<&ObsStats>,
    signature: &Signature,
) -> Result<Vec<u8>, ExportError> {
    spec.validate()?;
    let get = |name: &str| params.get(name).cloned();
    let mut g = graph::Graph::default();
    step::build(&mut g, &get, spec, norm)?;
    let json = serde_json::to_string(signature).map_err(|e| ExportError::Unsupported(e.to_string()))?;
    let model = g.model(
        "soap-rl acting policy: one step per observation (see the soap-export crate docs)",
        &[(SIGNATURE_KEY, json)],
    );
    Ok(graph::to_bytes(&model)?)
}
