//! Loss tests: each loss against a plain-f64 loop evaluation of its formula (ARCHITECTURE.md, "Losses") from
//! the model's outputs, and SOAP's autograd gradient against central finite differences.

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::{LossCoefs, LossError, Minibatch};
use crate::algo::ppo::ppo_loss;
use crate::algo::ppoem::ppoem_loss;
use crate::algo::soap::soap_loss;
use crate::model::{OptionPolicy, PolicySpec};
use soap_envs::Space;

const B: usize = 12;

fn v1(t: &Tensor) -> Vec<f64> {
    t.to_dtype(DType::F64)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f64>()
        .unwrap()
}

fn randn(rng: &mut ChaCha8Rng, len: usize, scale: f64) -> Vec<f64> {
    (0..len).map(|_| scale * rng.sample::<f64, _>(StandardNormal)).collect()
}

/// Random rows of positive numbers summing to 1.
fn simplex(rng: &mut ChaCha8Rng, rows: usize, width: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(rows * width);
    for _ in 0..rows {
        let row: Vec<f64> = (0..width).map(|_| rng.random::<f64>() + 0.05).collect();
        let sum: f64 = row.iter().sum();
        out.extend(row.iter().map(|x| x / sum));
    }
    out
}

fn tensor(values: Vec<f64>, shape: &[usize], dtype: DType) -> Tensor {
    Tensor::from_vec(values, shape.to_vec(), &Device::Cpu)
        .unwrap()
        .to_dtype(dtype)
        .unwrap()
}

/// Adds N(0, scale²) noise to every parameter: the "current" policy after some updates.
fn perturb(varmap: &VarMap, scale: f64, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let noise = tensor(randn(&mut rng, var.elem_count(), scale), var.dims(), var.dtype());
        var.set(&var.as_tensor().add(&noise).unwrap()).unwrap();
    }
}

/// A minibatch whose behaviour quantities come from the model's current parameters.
fn behaviour_batch(model: &OptionPolicy, seed: u64, adv_dims: &[usize], with_joint: bool) -> Minibatch {
    let spec = model.spec().clone();
    let n = spec.n_options;
    let dt = model.dtype();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let obs = match &spec.obs_space {
        Space::Discrete(k) => (0..B).map(|_| rng.random_range(0..*k) as f64).collect(),
        Space::Box { low, .. } => randn(&mut rng, B * low.len(), 1.0),
    };
    let obs = tensor(obs, &[B, spec.raw_obs_dim()], DType::F32);
    let actions = match &spec.action_space {
        Space::Discrete(k) => Tensor::from_vec(
            (0..B).map(|_| rng.random_range(0..*k as u32)).collect::<Vec<_>>(),
            B,
            &Device::Cpu,
        )
        .unwrap(),
        Space::Box { low, .. } => tensor(randn(&mut rng, B * low.len(), 1.0), &[B, low.len()], DType::F32),
    };
    let feats = model.features(&obs).unwrap();
    let (p_old, log_pi_old, _) = model.joint(&feats, &actions).unwrap();
    let psi_old = model.transition(&feats, &actions).unwrap();
    let zeta = simplex(&mut rng, B, n);
    let p = v1(&p_old);
    let alpha: Vec<f64> = (0..B)
        .map(|b| (0..n * n).map(|i| zeta[b * n + i / n] * p[b * n * n + i]).sum())
        .collect();
    let adv_len: usize = adv_dims.iter().product();
    Minibatch {
        obs,
        actions,
        zeta: tensor(zeta, &[B, n], DType::F32),
        alpha: tensor(alpha, &[B], DType::F32),
        log_pi_old: log_pi_old.detach().to_dtype(DType::F32).unwrap(),
        psi_old: psi_old.detach().to_dtype(DType::F32).unwrap(),
        returns: tensor(randn(&mut rng, B * n, 1.0), &[B, n], DType::F32),
        values_old: tensor(randn(&mut rng, B * n, 1.0), &[B, n], dt),
        adv: tensor(
            randn(&mut rng, adv_len, 2.0).iter().map(|x| x + 0.3).collect(),
            adv_dims,
            DType::F32,
        ),
        joint: with_joint.then(|| tensor(simplex(&mut rng, B, n * n), &[B, n, n], DType::F32)),
        prev_option: None,
    }
}

/// SB3 normalisation in f64.
fn normalized(x: &[f64]) -> Vec<f64> {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let std = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt();
    x.iter().map(|v| (v - mean) / (std + 1e-8)).collect()
}

/// Current-policy outputs: (p_new B×n×n, log π B×n, entropy B×n, values B×n).
fn current(model: &OptionPolicy, mb: &Minibatch) -> (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
    let feats = model.features(&mb.obs).unwrap();
    let (p, lp, ent) = model.joint(&feats, &mb.actions).unwrap();
    (v1(&p), v1(&lp), v1(&ent), v1(&model.values(&feats).unwrap()))
}

fn close(got: f32, want: f64, what: &str) {
    assert!(
        (f64::from(got) - want).abs() <= 2e-5 * (1.0 + want.abs()),
        "{what}: {got} vs {want}"
    );
}

fn kl_stats(ratio: &[f64], eps: f64) -> (f64, f64) {
    let kl = ratio.iter().map(|r| (r - 1.0) - r.ln()).sum::<f64>() / ratio.len() as f64;
    let frac = ratio.iter().filter(|r| (*r - 1.0).abs() > eps).count() as f64 / ratio.len() as f64;
    (kl, frac)
}

fn option_model(seed: u64) -> (VarMap, OptionPolicy) {
    let varmap = VarMap::new();
    let model = OptionPolicy::new(
        &PolicySpec::new(3, Space::Discrete(5), Space::Discrete(3)),
        &varmap,
        seed,
    )
    .unwrap();
    (varmap, model)
}

const COEFS: LossCoefs = LossCoefs {
    clip_coef: 0.2,
    ent_coef: 0.01,
    vf_coef: 0.5,
    norm_adv: true,
    ppoc_variant: crate::loss::PpocVariant::Authors,
    ppoc_baseline: crate::loss::PpocBaseline::State,
};

#[test]
fn soap_loss_matches_loop_reference() {
    let (varmap, model) = option_model(1);
    let n = 3;
    let mb = behaviour_batch(&model, 2, &[B, n], false);
    perturb(&varmap, 0.4, 3);
    let out = soap_loss(&model, &mb, &COEFS).unwrap();
    let (p_new, _, ent, values) = current(&model, &mb);
    let (p_old, zeta, alpha) = (v1(&mb.log_pi_old), v1(&mb.zeta), v1(&mb.alpha));
    let (psi_old, ret, g) = (v1(&mb.psi_old), v1(&mb.returns), normalized(&v1(&mb.adv)));
    let (mut pl, mut vl, mut ratio) = (0.0, 0.0, vec![0.0; B]);
    for b in 0..B {
        for z in 0..n {
            for zp in 0..n {
                let i = (b * n + z) * n + zp;
                let old = p_old[b * n + z].exp() * psi_old[i];
                let clipped = p_new[i].clamp(0.8 * old, 1.2 * old);
                let gz = g[b * n + zp];
                pl -= zeta[b * n + z] / alpha[b] * (gz * p_new[i]).min(gz * clipped) / B as f64;
                ratio[b] += zeta[b * n + z] * p_new[i] / alpha[b];
            }
            vl += zeta[b * n + z] * (ret[b * n + z] - values[b * n + z]).powi(2) / B as f64;
        }
    }
    let h = ent.iter().sum::<f64>() / ent.len() as f64;
    let (kl, frac) = kl_stats(&ratio, 0.2);
    assert!(
        frac > 0.0 && frac < 1.0,
        "the perturbation should clip some samples, clipfrac {frac}"
    );
    close(out.stats.policy_loss, pl, "policy_loss");
    close(out.stats.value_loss, vl, "value_loss");
    close(out.stats.entropy, h, "entropy");
    close(out.stats.approx_kl, kl, "approx_kl");
    close(out.stats.clipfrac, frac, "clipfrac");
    close(out.loss.to_scalar::<f32>().unwrap(), pl + 0.5 * vl - 0.01 * h, "loss");
}

#[test]
fn ppoem_loss_matches_loop_reference() {
    let (varmap, model) = option_model(4);
    let n = 3;
    let mb = behaviour_batch(&model, 5, &[B, n, n], true);
    perturb(&varmap, 0.4, 6);
    let out = ppoem_loss(&model, &mb, &COEFS).unwrap();
    let (p_new, _, ent, values) = current(&model, &mb);
    let (lp_old, psi_old, zeta, alpha) = (v1(&mb.log_pi_old), v1(&mb.psi_old), v1(&mb.zeta), v1(&mb.alpha));
    let (ret, q, j) = (
        v1(&mb.returns),
        normalized(&v1(&mb.adv)),
        v1(mb.joint.as_ref().unwrap()),
    );
    let (mut pl, mut vl, mut ratio) = (0.0, 0.0, vec![0.0; B]);
    for b in 0..B {
        for z in 0..n {
            let mut weight = 0.0;
            for zp in 0..n {
                let i = (b * n + z) * n + zp;
                let r = p_new[i] / (lp_old[b * n + z].exp() * psi_old[i]);
                pl -= j[i] * (q[i] * r).min(q[i] * r.clamp(0.8, 1.2)) / B as f64;
                weight += j[i];
                ratio[b] += zeta[b * n + z] * p_new[i] / alpha[b];
            }
            vl += weight * (ret[b * n + z] - values[b * n + z]).powi(2) / B as f64;
        }
    }
    let h = ent.iter().sum::<f64>() / ent.len() as f64;
    let (kl, frac) = kl_stats(&ratio, 0.2);
    close(out.stats.policy_loss, pl, "policy_loss");
    close(out.stats.value_loss, vl, "value_loss");
    close(out.stats.entropy, h, "entropy");
    close(out.stats.approx_kl, kl, "approx_kl");
    close(out.stats.clipfrac, frac, "clipfrac");
    close(out.loss.to_scalar::<f32>().unwrap(), pl + 0.5 * vl - 0.01 * h, "loss");
    let no_joint = Minibatch { joint: None, ..mb };
    assert!(matches!(
        ppoem_loss(&model, &no_joint, &COEFS),
        Err(LossError::MissingJoint)
    ));
}

#[test]
fn ppo_loss_matches_loop_reference() {
    let mut spec = PolicySpec::new(
        1,
        Space::Box {
            low: vec![-1.0; 3],
            high: vec![1.0; 3],
        },
        Space::Box {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        },
    );
    spec.with_transition = false;
    let varmap = VarMap::new();
    let model = OptionPolicy::new(&spec, &varmap, 7).unwrap();
    let mb = behaviour_batch(&model, 8, &[B, 1], false);
    perturb(&varmap, 0.3, 9);
    let coefs = LossCoefs {
        norm_adv: false,
        ..COEFS
    };
    let out = ppo_loss(&model, &mb, &coefs).unwrap();
    let (_, lp, ent, values) = current(&model, &mb);
    let (lp_old, ret, adv) = (v1(&mb.log_pi_old), v1(&mb.returns), v1(&mb.adv));
    let ratio: Vec<f64> = (0..B).map(|b| (lp[b] - lp_old[b]).exp()).collect();
    let pl = -(0..B)
        .map(|b| (adv[b] * ratio[b]).min(adv[b] * ratio[b].clamp(0.8, 1.2)))
        .sum::<f64>()
        / B as f64;
    let vl = (0..B).map(|b| (ret[b] - values[b]).powi(2)).sum::<f64>() / B as f64;
    let h = ent.iter().sum::<f64>() / B as f64;
    let (kl, frac) = kl_stats(&ratio, 0.2);
    assert!(frac > 0.0, "the perturbation should clip some samples");
    close(out.stats.policy_loss, pl, "policy_loss");
    close(out.stats.value_loss, vl, "value_loss");
    close(out.stats.entropy, h, "entropy");
    close(out.stats.approx_kl, kl, "approx_kl");
    close(out.stats.clipfrac, frac, "clipfrac");
    close(out.loss.to_scalar::<f32>().unwrap(), pl + 0.5 * vl - 0.01 * h, "loss");
}

#[test]
fn bad_minibatches_are_errors_not_panics() {
    let (_varmap, model) = option_model(10);
    let mb = behaviour_batch(&model, 11, &[B, 3], false);
    let wrong_adv = Minibatch {
        adv: Tensor::zeros((B, 2), DType::F32, &Device::Cpu).unwrap(),
        ..mb.clone()
    };
    assert!(matches!(
        soap_loss(&model, &wrong_adv, &COEFS),
        Err(LossError::Shape {
            field: "adv (GOA G)",
            ..
        })
    ));
    assert!(matches!(
        ppo_loss(&model, &mb, &COEFS),
        Err(LossError::Options { n: 3, .. })
    ));
    let wrong_zeta = Minibatch {
        zeta: Tensor::zeros(B, DType::F32, &Device::Cpu).unwrap(),
        ..mb
    };
    assert!(soap_loss(&model, &wrong_zeta, &COEFS).is_err());
}

#[test]
fn soap_gradient_matches_finite_differences() {
    let spec = PolicySpec::new(
        2,
        Space::Box {
            low: vec![-1.0; 3],
            high: vec![1.0; 3],
        },
        Space::Discrete(3),
    );
    let varmap = VarMap::new();
    let model = OptionPolicy::new_with_dtype(&spec, &varmap, 12, DType::F64).unwrap();
    let mb = behaviour_batch(&model, 13, &[B, 2], false);
    perturb(&varmap, 0.1, 14);
    let coefs = LossCoefs {
        clip_coef: 0.2,
        ent_coef: 0.05,
        vf_coef: 0.5,
        norm_adv: true,
        ppoc_variant: crate::loss::PpocVariant::Authors,
        ppoc_baseline: crate::loss::PpocBaseline::State,
    };
    let grads = soap_loss(&model, &mb, &coefs).unwrap().loss.backward().unwrap();
    let data = varmap.data().lock().unwrap().clone();
    let mut rng = ChaCha8Rng::seed_from_u64(15);
    for name in [
        "policy.head.weight",
        "policy.trunk.0.weight",
        "value.head.bias",
        "transition.logits.weight",
        "transition.gate.bias",
        "transition.mixer.1.weight",
    ] {
        let var = &data[name];
        let grad = v1(grads
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("no grad for {name}")));
        let base = v1(var.as_tensor());
        for _ in 0..3 {
            let k = rng.random_range(0..base.len());
            let h = 1e-6;
            let eval = |delta: f64| {
                let mut p = base.clone();
                p[k] += delta;
                var.set(&tensor(p, var.dims(), DType::F64)).unwrap();
                soap_loss(&model, &mb, &coefs).unwrap().loss.to_scalar::<f64>().unwrap()
            };
            let fd = (eval(h) - eval(-h)) / (2.0 * h);
            var.set(&tensor(base.clone(), var.dims(), DType::F64)).unwrap();
            assert!(
                (fd - grad[k]).abs() < 1e-6 * (1.0 + fd.abs()),
                "{name}[{k}]: fd {fd} vs autograd {}",
                grad[k]
            );
        }
    }
}
