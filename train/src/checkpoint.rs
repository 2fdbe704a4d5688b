//! Checkpoints (ARCHITECTURE.md, "Checkpoints"): parameters, optimiser moments, counters, RNG and environment state,
//! written atomically so a crash mid-write leaves the previous checkpoint intact.
//!
//! Layout of `RUN_DIR/checkpoint/`: `model.safetensors` (parameters by name),
//! `optimizer.safetensors` (Adam moments `m.NAME`, `v.NAME`), `state.json` ([`TrainState`]).
//! A new checkpoint is written to `checkpoint.tmp`, then swapped in by renames; the previous one
//! stays as `checkpoint.old`, the fallback [`load`] uses when the current one cannot be read.
use crate::agent::Agent;
use crate::progress::ProgressRow;
use crate::run_file::sync_path as sync_file;
use anyhow::{bail, Context, Result};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use soap_common::acting::{Collector, EpisodeStats};
use soap_common::candle_core::{safetensors as candle_safetensors, Device, Tensor};
use soap_common::config::TrainConfig;
use soap_common::normalize::NormStats;
use soap_common::optim::AdamState;
use soap_common::timing::PhaseTimes;
use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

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
    /// Environment steps trained on.
    pub env_steps: u64,
    /// The episodes whose steps were trained on (the window of the last 100 and the count).
    pub stats: EpisodeStats,
    /// Where the rollouts came from, and what of it a resume needs.
    pub source: SourceState,
    /// progress.csv's row of the last update, put back on resume when the file lacks it (its
    /// write failed, e.g. on a full disk, and this checkpoint was saved after). Absent in
    /// checkpoints written before it was kept.
    #[serde(default, with = "crate::progress::as_line")]
    pub last_row: Option<ProgressRow>,
    /// Where the run's time went up to this checkpoint (zero in checkpoints written before it
    /// was kept).
    #[serde(default)]
    pub time: PhaseTimes,
}

/// The part of a checkpoint that depends on where acting happens.
///
/// Externally tagged (`{"in_process": {...}}`): serde's internally tagged and flattened forms
/// buffer values and cannot carry the RNGs' u128 counters.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceState {
    /// In-process acting: the environments, their ζ, the sampling RNGs and the normaliser.
    InProcess {
        /// The collector as it stood after the last update.
        collector: Box<Collector>,
    },
    /// Actor processes: their envs live with them; the learner owns the merged normalisation
    /// statistics (runs with `ppo.normalize`).
    Actors {
        /// Merged VecNormalize statistics, broadcast with every weights version.
        normalizer: Option<NormStats>,
    },
}

impl TrainState {
    /// The run's normalisation statistics, wherever they are kept.
    pub fn normalizer(&self) -> Option<NormStats> {
        match &self.source {
            SourceState::InProcess { collector } => collector.normalizer().map(NormStats::of),
            SourceState::Actors { normalizer } => normalizer.clone(),
        }
    }
}

/// The checkpoint directory of a run.
pub fn dir(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoint")
}

/// The previous checkpoint, kept as the fallback when the current one cannot be read.
fn old_dir(run_dir: &Path) -> PathBuf {
    run_dir.join("checkpoint.old")
}

/// Whether `run_dir` holds a checkpoint (current or previous) that a fresh start would destroy.
pub fn exists(run_dir: &Path) -> bool {
    dir(run_dir).exists() || old_dir(run_dir).exists() || run_dir.join("checkpoint.tmp").exists()
}

/// Writes a checkpoint of `agent` and `state` into `run_dir/checkpoint`, atomically (see
/// [`Snapshot::write`]).
pub fn save(run_dir: &Path, agent: &Agent, state: TrainState) -> Result<()> {
    Snapshot::take(agent, state)?.write(run_dir)
}

/// One checkpoint writer at a time in this process: a stop that cannot wait for the training
/// loop ([`crate::shutdown::LastBoundary`]) may write while the loop reaches its own save.
static WRITER: Mutex<()> = Mutex::new(());

/// A checkpoint's contents at a rollout boundary, copied out of the agent: what [`save`] writes,
/// or what is kept of the last boundary for a stop that cannot wait for the loop. The files are
/// serialised only when written, since most kept boundaries never are.
#[derive(Clone)]
pub struct Snapshot {
    /// Parameters by name.
    params: HashMap<String, Tensor>,
    /// Adam moments, `m.NAME` and `v.NAME`.
    moments: HashMap<String, Tensor>,
    state: Arc<TrainState>,
}

impl Snapshot {
    /// Copies `agent`'s parameters and Adam moments, beside `state`.
    pub fn take(agent: &Agent, state: TrainState) -> Result<Self> {
        let adam = agent.adam.state();
        let mut moments: HashMap<String, Tensor> = HashMap::new();
        for (prefix, map) in [("m", adam.m), ("v", adam.v)] {
            for (name, values) in map {
                let len = values.len();
                moments.insert(format!("{prefix}.{name}"), Tensor::from_vec(values, len, &Device::Cpu)?);
            }
        }
        Ok(Snapshot {
            params: agent.params.tensors()?,
            moments,
            state: Arc::new(state),
        })
    }

    /// The state at the snapshot.
    pub fn state(&self) -> &TrainState {
        &self.state
    }

    /// The three files' bytes: `model.safetensors`, `optimizer.safetensors`, `state.json`.
    fn files(&self) -> Result<[(&'static str, Vec<u8>); 3]> {
        let model = safetensors::tensor::serialize(&self.params, None).context("cannot serialise the parameters")?;
        let optimizer =
            safetensors::tensor::serialize(&self.moments, None).context("cannot serialise the Adam moments")?;
        let state = serde_json::to_vec(&*self.state).context("cannot serialise the train state")?;
        Ok([
            ("model.safetensors", model),
            ("optimizer.safetensors", optimizer),
            ("state.json", state),
        ])
    }

    /// Writes the snapshot into `run_dir/checkpoint`, atomically: the files are written and
    /// fsynced in `checkpoint.tmp`, the current checkpoint becomes `checkpoint.old` (kept until
    /// the next save, so a later read error has a fallback), the new one is renamed in, and the
    /// run directory is fsynced so the renames survive a power loss. A crash at any point
    /// leaves a readable checkpoint or `checkpoint.old`.
    pub fn write(&self, run_dir: &Path) -> Result<()> {
        let _one_writer = WRITER.lock().unwrap_or_else(|e| e.into_inner());
        self.write_unlocked(run_dir)
    }

    /// [`Snapshot::write`], then the process exits with `code` before any other checkpoint
    /// writer can start (the lock is never released).
    pub fn write_and_exit(&self, run_dir: &Path, code: i32) -> ! {
        let _one_writer = WRITER.lock().unwrap_or_else(|e| e.into_inner());
        if let Err(e) = self.write_unlocked(run_dir) {
            tracing::error!("cannot write the checkpoint of update {}: {e:#}", self.state.updates);
        }
        std::process::exit(code)
    }

    fn write_unlocked(&self, run_dir: &Path) -> Result<()> {
        let files = self.files()?;
        let final_dir = dir(run_dir);
        let tmp = run_dir.join("checkpoint.tmp");
        let old = old_dir(run_dir);
        if tmp.exists() {
            fs::remove_dir_all(&tmp).with_context(|| format!("cannot clear {}", tmp.display()))?;
        }
        fs::create_dir_all(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?;
        for (file, bytes) in &files {
            fs::write(tmp.join(file), bytes).with_context(|| format!("cannot write {file}"))?;
            sync_file(&tmp.join(file))?;
        }
        sync_file(&tmp)?;
        if final_dir.join("state.json").exists() {
            if old.exists() {
                fs::remove_dir_all(&old).with_context(|| format!("cannot remove {}", old.display()))?;
            }
            fs::rename(&final_dir, &old).context("cannot move the previous checkpoint aside")?;
        } else if final_dir.exists() {
            // A half-written directory from an older layout: nothing in it is worth keeping.
            fs::remove_dir_all(&final_dir).with_context(|| format!("cannot remove {}", final_dir.display()))?;
        }
        fs::rename(&tmp, &final_dir).context("cannot move the new checkpoint in place")?;
        sync_file(run_dir)
    }
}

/// A loaded checkpoint.
pub struct Loaded {
    /// Counters, RNGs, environments.
    pub state: TrainState,
    /// Parameters by name.
    pub params: HashMap<String, Tensor>,
    /// Adam step and moments.
    pub adam: AdamState,
    /// The directory it was read from (`checkpoint` or the fallback `checkpoint.old`).
    pub from: PathBuf,
}

/// Reads the checkpoint of `run_dir`. When the current one is missing (a crash between
/// [`save`]'s two renames) a complete `checkpoint.tmp` is the newest one: its files were
/// fsynced before the first rename, and [`load_dir`] checks every one of them. When neither
/// can be read (a truncated file, a config that no longer validates) it falls back to
/// `checkpoint.old`, and fails naming every problem when nothing can be read.
pub fn load(run_dir: &Path) -> Result<Loaded> {
    let (current, tmp, old) = (dir(run_dir), run_dir.join("checkpoint.tmp"), old_dir(run_dir));
    if !exists(run_dir) {
        bail!(
            "no checkpoint in {} (expected {}/state.json)",
            run_dir.display(),
            current.display()
        );
    }
    let mut errors = Vec::new();
    let between_renames = !current.exists() && tmp.exists();
    let candidates = [
        (&current, !between_renames),
        (&tmp, between_renames),
        (&old, old.exists()),
    ];
    for (d, tried) in candidates {
        if !tried {
            continue;
        }
        match load_dir(d) {
            Ok(l) if errors.is_empty() => return Ok(l),
            Ok(l) => {
                let which = if d == &old {
                    "the previous checkpoint"
                } else {
                    "the checkpoint"
                };
                tracing::warn!("{}; resuming from {which} {}", errors.join("; "), d.display());
                return Ok(l);
            }
            Err(e) => errors.push(format!("{e:#}")),
        }
    }
    if between_renames {
        errors.insert(0, format!("{} is missing", current.display()));
    }
    bail!("no usable checkpoint in {}: {}", run_dir.display(), errors.join("; "))
}

fn load_dir(d: &Path) -> Result<Loaded> {
    let bytes = fs::read(d.join("state.json")).with_context(|| format!("cannot read {}/state.json", d.display()))?;
    let state: TrainState =
        serde_json::from_slice(&bytes).with_context(|| format!("malformed {}/state.json", d.display()))?;
    state
        .config
        .validate()
        .map_err(|e| anyhow::anyhow!("{}/state.json: invalid config: {e}", d.display()))?;
    let params = candle_safetensors::load(d.join("model.safetensors"), &Device::Cpu)
        .with_context(|| format!("cannot read {}/model.safetensors", d.display()))?;
    if let Some((name, _)) = params.iter().find(|(_, t)| !all_finite(t)) {
        bail!("{}/model.safetensors: parameter {name} is not finite", d.display());
    }
    let moments = candle_safetensors::load(d.join("optimizer.safetensors"), &Device::Cpu)
        .with_context(|| format!("cannot read {}/optimizer.safetensors", d.display()))?;
    let mut adam = AdamState {
        step: state.adam_step,
        ..AdamState::default()
    };
    for (key, t) in moments {
        let values: Vec<f32> = t.to_vec1()?;
        match key.split_once('.') {
            Some(("m", name)) => adam.m.insert(name.to_string(), values),
            Some(("v", name)) => adam.v.insert(name.to_string(), values),
            _ => bail!("unexpected tensor {key} in {}/optimizer.safetensors", d.display()),
        };
    }
    Ok(Loaded {
        state,
        params,
        adam,
        from: d.to_path_buf(),
    })
}

fn all_finite(t: &Tensor) -> bool {
    t.flatten_all()
        .and_then(|t| t.to_vec1::<f32>())
        .is_ok_and(|v| v.iter().all(|x| x.is_finite()))
}

/// Restores parameters and optimiser state into a freshly built agent of the same spec.
pub fn restore_agent(agent: &mut Agent, loaded: &Loaded) -> Result<()> {
    agent
        .params
        .load(&loaded.params)
        .with_context(|| format!("cannot restore the parameters of {}", loaded.from.display()))?;
    agent
        .adam
        .load_state(loaded.adam.clone())
        .context("cannot restore Adam")?;
    Ok(())
}
