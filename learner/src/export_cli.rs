//! `learner export --run-dir DIR`: the run's acting policy as an ONNX graph (ARCHITECTURE.md,
//! "Exporting a policy"), and optionally a reference trajectory of our own inference to check
//! the graph against in another runtime.
use crate::cli::{ExportArgs, ExportFormat};
use anyhow::{Context, Result};
use safetensors::tensor::{Dtype, TensorView};
use soap_common::acting::{play, Played, Until};
use soap_common::model::ActionKind;
use soap_export::{export, ObsStats, Signature};
use soap_train::played::{load_policy, Checkpointed};
use std::collections::HashMap;
use std::ops::ControlFlow;
use std::path::Path;

/// Exports the checkpoint in `args.run_dir`.
pub fn run(args: &ExportArgs) -> Result<()> {
    let ExportFormat::Onnx = args.format;
    let Checkpointed {
        config,
        spec,
        params,
        policy,
        normalizer,
    } = load_policy(&args.run_dir)?;
    let stats = normalizer.as_ref().map(|norm| ObsStats {
        mean: norm.obs_rms().mean().to_vec(),
        var: norm.obs_rms().var().to_vec(),
    });
    let mut signature = Signature::of(&spec, &config.env, &config.algo.to_string(), stats.is_some());
    if soap_envs::gym::gym_id(&config.env).is_some() {
        signature.gym = serde_json::to_value(&config.gym)?;
    }
    let bytes = export(&spec, &params, stats.as_ref(), &signature).context("building the ONNX graph")?;
    let out = args.out.clone().unwrap_or_else(|| args.run_dir.join("policy.onnx"));
    soap_train::run_file::write_atomic(&out, &bytes).with_context(|| format!("writing {}", out.display()))?;
    println!(
        "{} {} policy: {} ({} bytes)",
        config.algo,
        config.env,
        out.display(),
        bytes.len()
    );
    if let Some(path) = &args.reference {
        let mut trace = Trace::default();
        play(
            &config.env,
            &policy,
            normalizer.as_ref(),
            Until::Steps(args.reference_steps as usize),
            args.seed,
            false,
            &mut |p| {
                trace.push(p, spec.action_kind());
                ControlFlow::Continue(())
            },
        )
        .context("playing the reference trajectory")?;
        trace.write(path, &signature, args.seed)?;
        println!("reference: {} steps in {}", trace.steps, path.display());
    }
    Ok(())
}

/// What our own inference computed at every step, as rows of the graph's inputs and outputs.
#[derive(Default)]
struct Trace {
    steps: usize,
    f32s: HashMap<&'static str, Vec<f32>>,
    episode_start: Vec<u8>,
    log_std: Vec<f32>,
}

impl Trace {
    fn push(&mut self, p: &Played, kind: ActionKind) {
        self.steps += 1;
        self.episode_start.push(p.episode_start as u8);
        let mut add = |name: &'static str, v: &[f32]| self.f32s.entry(name).or_default().extend_from_slice(v);
        add("obs", p.obs);
        add("state", p.state);
        add("state_out", p.state_out);
        add("values", &p.out.values);
        add("action", p.action);
        add("zeta", p.zeta);
        match kind {
            ActionKind::Discrete(_) => add("log_probs", &p.out.dist),
            ActionKind::Continuous(_) => {
                add("mean", &p.out.dist);
                self.log_std.clone_from(&p.out.log_std);
            }
        }
    }

    /// Writes the rows as safetensors, each tensor `steps × …` (flat per step).
    fn write(&self, path: &Path, signature: &Signature, seed: u64) -> Result<()> {
        let t = self.steps;
        let bytes = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let mut owned: Vec<(String, Vec<u8>, Vec<usize>, Dtype)> = self
            .f32s
            .iter()
            .map(|(name, v)| (name.to_string(), bytes(v), vec![t, v.len() / t.max(1)], Dtype::F32))
            .collect();
        owned.push(("episode_start".into(), self.episode_start.clone(), vec![t], Dtype::U8));
        if !self.log_std.is_empty() {
            owned.push((
                "log_std".into(),
                bytes(&self.log_std),
                vec![self.log_std.len()],
                Dtype::F32,
            ));
        }
        let views = owned
            .iter()
            .map(|(name, data, shape, dtype)| Ok((name.clone(), TensorView::new(*dtype, shape.clone(), data)?)))
            .collect::<Result<Vec<_>, safetensors::SafeTensorError>>()?;
        let meta = HashMap::from([
            ("signature".to_string(), serde_json::to_string(signature)?),
            ("seed".to_string(), seed.to_string()),
        ]);
        let data = safetensors::serialize(views, Some(meta))?;
        soap_train::run_file::write_atomic(path, &data).with_context(|| format!("writing {}", path.display()))
    }
}
