//! Checkpoints (DESIGN §8): parameters, optimiser moments, counters, RNG and environment state,
//! written atomically so a crash mid-write leaves the previous checkpoint intact.
//!
//! Layout of `RUN_DIR/checkpoint/`: `model.safetensors` (parameters by name),
//! `optimizer.safetensors` (Adam moments `m.NAME`, `v.NAME`), `state.json` ([`TrainState`]).
//! A new checkpoint is written to `checkpoint.tmp`, then swapped in by renames.
use crate::agent::Agent;
use anyhow::{bail, Context, Result};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use soap_common::acting::{Collector, EpisodeStats};
use soap_common::candle_core::{safetensors, Device, Tensor};
use soap_common::config::TrainConfig;
use soap_common::normalize::NormStats;
use soap_common::optim::AdamState;
use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

/// Everything besides tensors that a resumed run needs to continue bit-for-bit.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainState {
    /// The run's config (a resume may only raise `total_steps`).
    pub config: TrainConfig,
    /// Updates done.
    pub updates: u64,
    /// Weights version (one per update).
    pub version: u64,
    /// Wall-clock seconds spent over all invocations.
    pub wall_s: f64,
    /// Adam's step count (the moments are in `optimizer.safetensors`).
    pub adam_step: u64,
    /// Minibatch shuffling RNG.
    pub updater_rng: ChaCha8Rng,
    /// Environments, ζ, sampling RNGs, episode statistics of an in-process run; `None` when
    /// the envs live in actor processes (a distributed run).
    pub collector: Option<Collector>,
    /// Environment steps trained on (a distributed run; in-process runs count in `collector`).
    #[serde(default)]
    pub env_steps: u64,
    /// Episode statistics reported by actors (a distributed run).
    #[serde(default)]
    pub stats: EpisodeStats,
    /// The run's normalisation statistics merged from actor reports (a distributed run with
    /// `ppo.normalize`; in-process runs keep them in the collector).
    #[serde(default)]
    pub normalizer: Option<NormStats>,
}

/// The checkpoint directory of a run.
pub fn dir(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoint")
}

/// Writes a checkpoint of `agent` and `state` into `run_dir/checkpoint`, atomically.
pub fn save(run_dir: &Path, agent: &Agent, state: &TrainState) -> Result<()> {
    let final_dir = dir(run_dir);
    let tmp = run_dir.join("checkpoint.tmp");
    let old = run_dir.join("checkpoint.old");
    if tmp.exists() {
        fs::remove_dir_all(&tmp).with_context(|| format!("cannot clear {}", tmp.display()))?;
    }
    fs::create_dir_all(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;

    agent
        .varmap
        .save(tmp.join("model.safetensors"))
        .context("cannot write model.safetensors")?;
    let adam = agent.adam.state();
    let mut moments: HashMap<String, Tensor> = HashMap::new();
    for (prefix, map) in [("m", &adam.m), ("v", &adam.v)] {
        for (name, values) in map {
            moments.insert(
                format!("{prefix}.{name}"),
                Tensor::from_slice(values, values.len(), &Device::Cpu)?,
            );
        }
    }
    safetensors::save(&moments, tmp.join("optimizer.safetensors")).context("cannot write optimizer.safetensors")?;
    let json = serde_json::to_vec(state).context("cannot serialise the train state")?;
    write_synced(&tmp.join("state.json"), &json)?;

    if old.exists() {
        fs::remove_dir_all(&old)?;
    }
    if final_dir.exists() {
        fs::rename(&final_dir, &old).context("cannot move the previous checkpoint aside")?;
    }
    fs::rename(&tmp, &final_dir).context("cannot move the new checkpoint in place")?;
    if old.exists() {
        fs::remove_dir_all(&old)?;
    }
    Ok(())
}

/// A loaded checkpoint.
pub struct Loaded {
    /// Counters, RNGs, environments.
    pub state: TrainState,
    /// Parameters by name.
    pub params: HashMap<String, Tensor>,
    /// Adam step and moments.
    pub adam: AdamState,
}

/// Reads the checkpoint of `run_dir` (falling back to `checkpoint.old` when a crash happened
/// between the two renames of [`save`]).
pub fn load(run_dir: &Path) -> Result<Loaded> {
    let mut d = dir(run_dir);
    if !d.join("state.json").exists() {
        let old = run_dir.join("checkpoint.old");
        if old.join("state.json").exists() {
            d = old;
        } else {
            bail!(
                "no checkpoint in {} (expected {}/state.json)",
                run_dir.display(),
                d.display()
            );
        }
    }
    let bytes = fs::read(d.join("state.json")).with_context(|| format!("cannot read {}/state.json", d.display()))?;
    let state: TrainState =
        serde_json::from_slice(&bytes).with_context(|| format!("malformed {}/state.json", d.display()))?;
    let params =
        safetensors::load(d.join("model.safetensors"), &Device::Cpu).context("cannot read model.safetensors")?;
    let moments = safetensors::load(d.join("optimizer.safetensors"), &Device::Cpu)
        .context("cannot read optimizer.safetensors")?;
    let mut adam = AdamState {
        step: state.adam_step,
        ..AdamState::default()
    };
    for (key, t) in moments {
        let values: Vec<f32> = t.to_vec1()?;
        match key.split_once('.') {
            Some(("m", name)) => adam.m.insert(name.to_string(), values),
            Some(("v", name)) => adam.v.insert(name.to_string(), values),
            _ => bail!("unexpected tensor {key} in optimizer.safetensors"),
        };
    }
    Ok(Loaded { state, params, adam })
}

/// Restores parameters and optimiser state into a freshly built agent of the same spec.
pub fn restore_agent(agent: &mut Agent, loaded: &Loaded) -> Result<()> {
    let data = agent
        .varmap
        .data()
        .lock()
        .map_err(|_| anyhow::anyhow!("VarMap lock poisoned"))?;
    for (name, var) in data.iter() {
        let t = loaded
            .params
            .get(name)
            .with_context(|| format!("checkpoint lacks parameter {name}"))?;
        var.set(t)
            .with_context(|| format!("parameter {name} has the wrong shape in the checkpoint"))?;
    }
    if data.len() != loaded.params.len() {
        bail!(
            "checkpoint has {} parameters, the model {}",
            loaded.params.len(),
            data.len()
        );
    }
    drop(data);
    agent
        .adam
        .load_state(loaded.adam.clone())
        .context("cannot restore Adam")?;
    Ok(())
}

fn write_synced(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    let mut f = fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    f.write_all(bytes)
        .with_context(|| format!("cannot write {}", path.display()))?;
    f.sync_all()
        .with_context(|| format!("cannot sync {}", path.display()))?;
    Ok(())
}
