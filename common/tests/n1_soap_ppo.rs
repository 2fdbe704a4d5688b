//! ARCHITECTURE.md, "The PPO loss"; docs/testing.md: with one option SOAP is PPO.
//!
//! With n = 1: ζ = 1, π_ψ ≡ 1, α = π_old(a|s), the GOA is the advantage, and
//! `−ζ/α·min(G·p_new, G·clip(p_new, (1−ε)p_old, (1+ε)p_old)) = −min(A·r, A·clip(r, 1−ε, 1+ε))`.
//! A one-option SOAP net (with its transition model) and a plain PPO net built from the same
//! seed share their policy and value parameters; after one Adam step away from the behaviour
//! policy (so that clipping is active on part of the batch), both losses, every logged
//! statistic and every shared gradient must agree, and the transition model must get no gradient.

mod support;

use soap_common::algo::{ppo::ppo_loss, soap::soap_loss};
use soap_common::candle_core::{DType, Device, Tensor};
use soap_common::candle_nn::VarMap;
use soap_common::loss::{LossCoefs, LossOutput, Minibatch};
use soap_common::model::{OptionPolicy, PolicySpec};
use soap_common::optim::{sorted_vars, Adam, AdamConfig, FlatParams};
use soap_envs::Space;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use support::{randn, v1};

const B: usize = 64;

/// A batch collected by `behaviour` (the one-option SOAP net at its initial parameters).
fn batch(behaviour: &OptionPolicy, rng: &mut ChaCha8Rng) -> Minibatch {
    let spec = behaviour.spec();
    let dev = Device::Cpu;
    let obs = Tensor::from_vec(randn(rng, B * spec.raw_obs_dim(), 1.0), (B, spec.raw_obs_dim()), &dev).unwrap();
    let actions = match &spec.action_space {
        Space::Discrete(k) => Tensor::from_vec(
            (0..B).map(|_| rng.random_range(0..*k as u32)).collect::<Vec<_>>(),
            B,
            &dev,
        )
        .unwrap(),
        Space::Box { low, .. } => Tensor::from_vec(randn(rng, B * low.len(), 1.0), (B, low.len()), &dev).unwrap(),
    };
    let feats = behaviour.features(&obs).unwrap();
    let (p_old, log_pi_old, _) = behaviour.joint(&feats, &actions).unwrap();
    let psi_old = behaviour.transition(&feats, &actions).unwrap().detach();
    // α = Σ_{z,z'} ζ P with ζ = 1.
    let alpha = p_old.detach().reshape(B).unwrap();
    // Varied advantages with a non-zero mean so normalisation matters.
    let adv: Vec<f32> = randn(rng, B, 2.0).into_iter().map(|a| a + 0.5).collect();
    Minibatch {
        obs,
        actions,
        zeta: Tensor::ones((B, 1), DType::F32, &dev).unwrap(),
        alpha,
        log_pi_old: log_pi_old.detach(),
        psi_old,
        returns: Tensor::from_vec(randn(rng, B, 1.0), (B, 1), &dev).unwrap(),
        values_old: behaviour.values(&feats).unwrap().detach(),
        adv: Tensor::from_vec(adv, (B, 1), &dev).unwrap(),
        joint: None,
        prev_option: None,
    }
}

fn close(a: f32, b: f32, tol: f32, what: &str) {
    assert!(
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs())),
        "{what}: SOAP {a} vs PPO {b}"
    );
}

fn compare_outputs(soap: &LossOutput, ppo: &LossOutput) {
    close(
        soap.loss.to_scalar::<f32>().unwrap(),
        ppo.loss.to_scalar::<f32>().unwrap(),
        1e-5,
        "loss",
    );
    close(soap.stats.policy_loss, ppo.stats.policy_loss, 1e-5, "policy_loss");
    close(soap.stats.value_loss, ppo.stats.value_loss, 1e-5, "value_loss");
    close(soap.stats.entropy, ppo.stats.entropy, 1e-5, "entropy");
    close(soap.stats.approx_kl, ppo.stats.approx_kl, 1e-4, "approx_kl");
    assert_eq!(soap.stats.clipfrac, ppo.stats.clipfrac, "clipfrac");
}

fn check(action_space: Space, seed: u64) {
    let obs_space = Space::Box {
        low: vec![-1.0; 4],
        high: vec![1.0; 4],
    };
    let soap_spec = PolicySpec::new(1, obs_space.clone(), action_space.clone());
    let ppo_spec = PolicySpec {
        with_transition: false,
        ..soap_spec.clone()
    };
    let (soap_vars, ppo_vars) = (VarMap::new(), VarMap::new());
    let soap_model = OptionPolicy::new(&soap_spec, &soap_vars, seed).unwrap();
    let ppo_model = OptionPolicy::new(&ppo_spec, &ppo_vars, seed).unwrap();

    let soap_named = sorted_vars(&soap_vars).unwrap();
    let ppo_named = sorted_vars(&ppo_vars).unwrap();
    let shared: Vec<&String> = ppo_named.iter().map(|(k, _)| k).collect();
    for (name, var) in &ppo_named {
        let other = &soap_named.iter().find(|(k, _)| k == name).expect("shared parameter").1;
        assert_eq!(v1(var.as_tensor()), v1(other.as_tensor()), "{name} differs at init");
    }
    assert!(soap_named.iter().any(|(k, _)| k.starts_with("transition.")));

    let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
    let mb = batch(&soap_model, &mut rng);
    let coefs = LossCoefs {
        clip_coef: 0.2,
        ent_coef: 0.01,
        vf_coef: 0.5,
        norm_adv: true,
        ppoc_variant: soap_common::loss::PpocVariant::Authors,
        ppoc_baseline: soap_common::loss::PpocBaseline::State,
    };

    // Before any update the ratios are 1: the two losses must already agree.
    compare_outputs(
        &soap_loss(&soap_model, &mb, &coefs).unwrap(),
        &ppo_loss(&ppo_model, &mb, &coefs).unwrap(),
    );

    // One Adam step of each net on its own loss moves both to the same perturbed policy.
    let config = AdamConfig {
        lr: 0.01,
        ..AdamConfig::default()
    };
    let step = |vars: &VarMap, store| {
        let mut params = FlatParams::new(vars).unwrap();
        let (mut grads, mut active) = (Vec::new(), Vec::new());
        params.gather_grads(&store, &mut grads, &mut active).unwrap();
        Adam::new(&params, config).step(&mut params.values, &grads, &active);
        params.push().unwrap();
    };
    step(
        &soap_vars,
        soap_loss(&soap_model, &mb, &coefs).unwrap().loss.backward().unwrap(),
    );
    step(
        &ppo_vars,
        ppo_loss(&ppo_model, &mb, &coefs).unwrap().loss.backward().unwrap(),
    );
    for (name, var) in &ppo_named {
        let soap_var = &soap_named.iter().find(|(k, _)| k == name).unwrap().1;
        let (a, b) = (v1(soap_var.as_tensor()), v1(var.as_tensor()));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-4, "{name} after one step: SOAP {x} vs PPO {y}");
        }
        // Continue from exactly the same point.
        soap_var.set(var.as_tensor()).unwrap();
    }

    let soap_out = soap_loss(&soap_model, &mb, &coefs).unwrap();
    let ppo_out = ppo_loss(&ppo_model, &mb, &coefs).unwrap();
    assert!(
        ppo_out.stats.clipfrac > 0.0 && ppo_out.stats.clipfrac < 1.0,
        "clipping must be active on some samples, clipfrac {}",
        ppo_out.stats.clipfrac
    );
    assert!(ppo_out.stats.approx_kl > 1e-5, "the policy must have moved");
    compare_outputs(&soap_out, &ppo_out);
    eprintln!(
        "seed {seed}: clipfrac {}, approx_kl {:.3e}",
        ppo_out.stats.clipfrac, ppo_out.stats.approx_kl
    );

    let soap_grads = soap_out.loss.backward().unwrap();
    let ppo_grads = ppo_out.loss.backward().unwrap();
    for (name, soap_var) in &soap_named {
        let soap_grad = soap_grads.get(soap_var.as_tensor()).map(v1);
        if shared.contains(&name) {
            let ppo_var = &ppo_named.iter().find(|(k, _)| k == name).unwrap().1;
            let ppo_grad = v1(ppo_grads.get(ppo_var.as_tensor()).expect("PPO gradient"));
            let soap_grad = soap_grad.unwrap_or_else(|| panic!("no SOAP gradient for {name}"));
            let scale = ppo_grad.iter().fold(0.0f32, |m, g| m.max(g.abs()));
            assert!(
                scale > 0.0,
                "{name} has a zero gradient: the comparison would be vacuous"
            );
            for (i, (s, p)) in soap_grad.iter().zip(&ppo_grad).enumerate() {
                assert!(
                    (s - p).abs() <= 1e-5 * scale.max(1e-3),
                    "grad {name}[{i}]: SOAP {s} vs PPO {p}"
                );
            }
        } else {
            let max = soap_grad.map_or(0.0, |g| g.iter().fold(0.0f32, |m, x| m.max(x.abs())));
            assert!(max < 1e-7, "transition parameter {name} has gradient {max}");
        }
    }
}

#[test]
fn n1_soap_equals_ppo() {
    check(Space::Discrete(3), 1);
    check(Space::Discrete(5), 2);
    check(
        Space::Box {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        },
        3,
    );
    // HalfCheetah-v5's action space (6 joints in [−1, 1]).
    check(
        Space::Box {
            low: vec![-1.0; 6],
            high: vec![1.0; 6],
        },
        4,
    );
}
