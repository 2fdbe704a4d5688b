//! A behaviour minibatch for a model, without an environment: random observations and actions,
//! log π_old, ψ_old and α from the model's current parameters, random ζ, returns, advantages and
//! (PPOEM) posteriors. What the fast-path equality test and the update benches train on.

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::config::Algo;
use crate::loss::Minibatch;
use crate::model::{Features, OptionPolicy};
use soap_envs::Space;

fn randn(rng: &mut ChaCha8Rng, len: usize, scale: f32) -> Vec<f32> {
    (0..len).map(|_| scale * rng.sample::<f32, _>(StandardNormal)).collect()
}

/// Rows of positive numbers summing to 1.
fn simplex(rng: &mut ChaCha8Rng, rows: usize, width: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(rows * width);
    for _ in 0..rows {
        let row: Vec<f32> = (0..width).map(|_| rng.random::<f32>() + 0.05).collect();
        let sum: f32 = row.iter().sum();
        out.extend(row.iter().map(|x| x / sum));
    }
    out
}

fn t(v: Vec<f32>, shape: &[usize]) -> candle_core::Result<Tensor> {
    Tensor::from_vec(v, shape.to_vec(), &Device::Cpu)
}

/// `b` samples for `algo` whose behaviour quantities come from `model` as it is now.
pub fn behaviour_minibatch(model: &OptionPolicy, algo: Algo, b: usize, seed: u64) -> candle_core::Result<Minibatch> {
    let spec = model.spec().clone();
    let n = spec.n_options;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let obs = match (&spec.obs_space, spec.features) {
        (_, Features::NatureCnn { shape }) => (0..b * shape.iter().product::<usize>())
            .map(|_| rng.random_range(0..=255u8) as f32)
            .collect(),
        (Space::Discrete(k), _) => (0..b).map(|_| rng.random_range(0..*k) as f32).collect(),
        (Space::Box { low, .. }, _) => randn(&mut rng, b * low.len(), 1.0),
    };
    let obs = t(obs, &[b, spec.raw_obs_dim()])?;
    let actions = match &spec.action_space {
        Space::Discrete(k) => Tensor::from_vec(
            (0..b).map(|_| rng.random_range(0..*k as u32)).collect::<Vec<_>>(),
            b,
            &Device::Cpu,
        )?,
        Space::Box { low, .. } => t(randn(&mut rng, b * low.len(), 1.0), &[b, low.len()])?,
    };
    let feats = model.features(&obs)?;
    let (p_old, log_pi_old, _) = model.joint(&feats, &actions)?;
    let psi_old = model.transition(&feats, &actions)?.detach();
    let zeta = simplex(&mut rng, b, n);
    let p: Vec<f32> = p_old.flatten_all()?.to_vec1()?;
    let alpha: Vec<f32> = (0..b)
        .map(|s| (0..n * n).map(|i| zeta[s * n + i / n] * p[s * n * n + i]).sum())
        .collect();
    let adv = match algo {
        Algo::Soap => t(randn(&mut rng, b * n, 2.0), &[b, n])?,
        Algo::Ppoem => t(randn(&mut rng, b * n * n, 2.0), &[b, n, n])?,
        Algo::Ppo | Algo::PpoLstm => t(randn(&mut rng, b, 2.0), &[b, 1])?,
        Algo::Ppoc | Algo::Dac => candle_core::bail!("synthetic minibatches cover soap, ppoem and ppo, not {algo}"),
    };
    let joint = match algo {
        Algo::Ppoem => Some(t(simplex(&mut rng, b, n * n), &[b, n, n])?),
        _ => None,
    };
    Ok(Minibatch {
        obs,
        actions,
        zeta: t(zeta, &[b, n])?,
        alpha: t(alpha, &[b])?,
        log_pi_old: log_pi_old.detach(),
        psi_old,
        returns: t(randn(&mut rng, b * n, 1.0), &[b, n])?,
        values_old: t(randn(&mut rng, b * n, 1.0), &[b, n])?,
        adv,
        joint,
        prev_option: None,
    })
}
