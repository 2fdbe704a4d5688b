//! docs/comparison-algorithms.md, "Option-critic tests": with one option, PPOC's and DAC's sub-policy objectives are
//! PPO's.
//!
//! With n = 1 the option is always 0 (ζ = 1), π_Ω ≡ 1 and every option transition is 1. A PPO
//! net and a one-option PPOC (or DAC) net built from the same seed share their policy and value
//! parameters; after a perturbation of the shared parameters (so clipping is active on part of
//! the batch), the PPOC/DAC sub-policy part must equal PPO's loss, every logged statistic and
//! every shared gradient. Their own terms are then inert where they must be: PPOC's option-policy
//! term (and, in the authors' form, the option policy's entropy) is identically 0, its
//! termination term reaches only `option.*` (both forms); DAC's high-MDP ratio is
//! identically 1, so its surrogate has no gradient at all and the full DAC loss has PPO's
//! gradient on every `policy.*` parameter.

mod support;

use soap_common::algo::dac::{dac_loss, loss::dac_terms};
use soap_common::algo::ppo::ppo_loss;
use soap_common::algo::ppoc::{loss::ppoc_terms, ppoc_loss, shared_beta::shared_beta_terms};
use soap_common::candle_core::{DType, Device, Tensor};
use soap_common::candle_nn::VarMap;
use soap_common::loss::{LossCoefs, LossOutput, Minibatch, PpocVariant};
use soap_common::model::{OptionCritic, OptionPolicy, PolicySpec};
use soap_common::optim::sorted_vars;
use soap_envs::Space;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use support::{randn, v1};

const B: usize = 64;

const COEFS: LossCoefs = LossCoefs {
    clip_coef: 0.2,
    ent_coef: 0.01,
    vf_coef: 0.5,
    norm_adv: true,
    ppoc_variant: soap_common::loss::PpocVariant::Authors,
    ppoc_baseline: soap_common::loss::PpocBaseline::State,
};

fn t(v: Vec<f32>, shape: &[usize]) -> Tensor {
    Tensor::from_vec(v, shape.to_vec(), &Device::Cpu).unwrap()
}

/// A PPO net and a one-option net with the heads of `kind`, same seed, shared parameters equal.
fn nets(action_space: Space, kind: OptionCritic, seed: u64) -> (VarMap, OptionPolicy, VarMap, OptionPolicy) {
    let obs = Space::Box {
        low: vec![-1.0; 4],
        high: vec![1.0; 4],
    };
    let mut ppo_spec = PolicySpec::new(1, obs, action_space);
    ppo_spec.with_transition = false;
    let oc_spec = PolicySpec {
        option_critic: Some(kind),
        ..ppo_spec.clone()
    };
    let (ppo_vars, oc_vars) = (VarMap::new(), VarMap::new());
    let ppo = OptionPolicy::new(&ppo_spec, &ppo_vars, seed).unwrap();
    let oc = OptionPolicy::new(&oc_spec, &oc_vars, seed).unwrap();
    (ppo_vars, ppo, oc_vars, oc)
}

/// A batch acted by `behaviour` as PPO, PPOC (PPO's with `prev_option`) and DAC see it (`adv`,
/// `returns` B × 2 and `prev_option`, with the same low-MDP advantages and returns as PPO's).
fn batches(behaviour: &OptionPolicy, rng: &mut ChaCha8Rng) -> (Minibatch, Minibatch, Minibatch) {
    let spec = behaviour.spec();
    let obs = t(randn(rng, B * spec.raw_obs_dim(), 1.0), &[B, spec.raw_obs_dim()]);
    let actions = match &spec.action_space {
        Space::Discrete(k) => Tensor::from_vec(
            (0..B).map(|_| rng.random_range(0..*k as u32)).collect::<Vec<_>>(),
            B,
            &Device::Cpu,
        )
        .unwrap(),
        Space::Box { low, .. } => t(randn(rng, B * low.len(), 1.0), &[B, low.len()]),
    };
    let feats = behaviour.features(&obs).unwrap();
    let (log_pi_old, _) = behaviour.log_prob_entropy(&feats, &actions).unwrap();
    let log_pi_old = log_pi_old.detach();
    let adv: Vec<f32> = randn(rng, B, 2.0).into_iter().map(|a| a + 0.5).collect();
    let returns = randn(rng, B, 1.0);
    let ppo = Minibatch {
        obs,
        actions,
        zeta: Tensor::ones((B, 1), DType::F32, &Device::Cpu).unwrap(),
        alpha: log_pi_old.exp().unwrap().reshape(B).unwrap(),
        log_pi_old,
        psi_old: Tensor::ones((B, 1, 1), DType::F32, &Device::Cpu).unwrap(),
        returns: t(returns.clone(), &[B, 1]),
        values_old: behaviour.values(&feats).unwrap().detach(),
        adv: t(adv.clone(), &[B, 1]),
        joint: None,
        prev_option: None,
    };
    let (adv_high, ret_high) = (randn(rng, B, 2.0), randn(rng, B, 1.0));
    let pair = |a: &[f32], b: &[f32]| t(a.iter().zip(b).flat_map(|(x, y)| [*x, *y]).collect(), &[B, 2]);
    // Some samples start an episode (z_{t−1} = none), the others continue option 0.
    let prev: Vec<f32> = (0..B).map(|b| if b % 5 == 0 { 0.0 } else { 1.0 }).collect();
    let ppoc = Minibatch {
        prev_option: Some(t(prev.clone(), &[B, 1])),
        ..ppo.clone()
    };
    let dac = Minibatch {
        adv: pair(&adv, &adv_high),
        returns: pair(&returns, &ret_high),
        prev_option: Some(t(prev, &[B, 1])),
        ..ppo.clone()
    };
    (ppo, ppoc, dac)
}

/// Adds the same noise to the shared parameters of both nets.
fn perturb_shared(ppo_vars: &VarMap, oc_vars: &VarMap, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let oc = sorted_vars(oc_vars).unwrap();
    for (name, var) in sorted_vars(ppo_vars).unwrap() {
        let noise = t(randn(&mut rng, var.elem_count(), 0.3), var.dims());
        var.set(&var.as_tensor().add(&noise).unwrap()).unwrap();
        let other = &oc.iter().find(|(k, _)| *k == name).expect("shared parameter").1;
        other.set(var.as_tensor()).unwrap();
    }
}

fn compare_outputs(got: &LossOutput, ppo: &LossOutput) {
    let pairs = [
        (
            "loss",
            got.loss.to_scalar::<f32>().unwrap(),
            ppo.loss.to_scalar::<f32>().unwrap(),
        ),
        ("policy_loss", got.stats.policy_loss, ppo.stats.policy_loss),
        ("value_loss", got.stats.value_loss, ppo.stats.value_loss),
        ("entropy", got.stats.entropy, ppo.stats.entropy),
        ("approx_kl", got.stats.approx_kl, ppo.stats.approx_kl),
        ("clipfrac", got.stats.clipfrac, ppo.stats.clipfrac),
    ];
    for (what, a, b) in pairs {
        assert!((a - b).abs() <= 1e-5 * b.abs().max(1.0), "{what}: {a} vs PPO {b}");
    }
}

fn max_abs(v: &[f32]) -> f32 {
    v.iter().fold(0.0f32, |m, g| m.max(g.abs()))
}

/// `loss`'s gradient equals `ppo`'s on every parameter whose name starts with one of `prefixes`.
fn same_grads(oc_vars: &VarMap, loss: &Tensor, ppo_vars: &VarMap, ppo: &Tensor, prefixes: &[&str]) {
    let (g, gp) = (loss.backward().unwrap(), ppo.backward().unwrap());
    let ppo_named = sorted_vars(ppo_vars).unwrap();
    for (name, var) in sorted_vars(oc_vars).unwrap() {
        if !prefixes.iter().any(|p| name.starts_with(p)) {
            continue;
        }
        let pv = &ppo_named.iter().find(|(k, _)| *k == name).unwrap().1;
        let want = v1(gp.get(pv.as_tensor()).expect("PPO gradient"));
        let got = v1(g
            .get(var.as_tensor())
            .unwrap_or_else(|| panic!("no gradient for {name}")));
        let scale = max_abs(&want);
        assert!(
            scale > 0.0,
            "{name}: zero PPO gradient, the comparison would be vacuous"
        );
        for (i, (a, b)) in got.iter().zip(&want).enumerate() {
            assert!(
                (a - b).abs() <= 1e-5 * scale.max(1e-3),
                "grad {name}[{i}]: {a} vs PPO {b}"
            );
        }
    }
}

fn spaces() -> [Space; 2] {
    [
        Space::Discrete(3),
        Space::Box {
            low: vec![-1.0; 2],
            high: vec![1.0; 2],
        },
    ]
}

/// Both PPOC forms: the authors' (β per option, the termination reading z_{t−1}, the option
/// entropy) and the soap-rl variant (one shared β).
#[test]
fn n1_ppoc_equals_ppo() {
    for (k, space) in spaces().into_iter().enumerate() {
        for (kind, variant) in [
            (OptionCritic::Ppoc, PpocVariant::Authors),
            (OptionCritic::PpocSharedBeta, PpocVariant::SoapRl),
        ] {
            let seed = 10 + k as u64;
            let coefs = LossCoefs {
                ppoc_variant: variant,
                ..COEFS
            };
            let (ppo_vars, ppo, oc_vars, oc) = nets(space.clone(), kind, seed);
            let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
            let (ppo_mb, ppoc_mb, _) = batches(&ppo, &mut rng);
            perturb_shared(&ppo_vars, &oc_vars, seed + 7);
            let want = ppo_loss(&ppo, &ppo_mb, &coefs).unwrap();
            assert!(
                want.stats.clipfrac > 0.0 && want.stats.clipfrac < 1.0,
                "clipfrac {}",
                want.stats.clipfrac
            );
            let (sub_policy, option_policy) = match variant {
                PpocVariant::Authors => {
                    let terms = ppoc_terms(&oc, &ppoc_mb, &coefs).unwrap();
                    let h = terms.option_entropy.to_scalar::<f32>().unwrap();
                    assert_eq!(h, 0.0, "H(π_Ω) ≡ 0 with n = 1");
                    (terms.ppo, terms.option_policy)
                }
                PpocVariant::SoapRl => {
                    let terms = shared_beta_terms(&oc, &ppoc_mb, &coefs).unwrap();
                    (terms.ppo, terms.option_policy)
                }
            };
            compare_outputs(&sub_policy, &want);
            let l_omega = option_policy.to_scalar::<f32>().unwrap();
            assert_eq!(l_omega, 0.0, "{variant:?}: log π_Ω ≡ 0 with n = 1");
            // The full PPOC loss (termination and option terms included) has PPO's gradient on
            // every shared parameter: its own terms reach only option.*.
            let full = ppoc_loss(&oc, &ppoc_mb, &coefs).unwrap();
            same_grads(&oc_vars, &full.loss, &ppo_vars, &want.loss, &["policy.", "value."]);
            let g = option_policy.backward().unwrap();
            for (name, var) in sorted_vars(&oc_vars).unwrap() {
                let m = g.get(var.as_tensor()).map_or(0.0, |t| max_abs(&v1(t)));
                assert!(m == 0.0, "{variant:?}: the option-policy term moves {name} by {m}");
            }
        }
    }
}

#[test]
fn n1_dac_equals_ppo() {
    for (k, space) in spaces().into_iter().enumerate() {
        let seed = 20 + k as u64;
        let (ppo_vars, ppo, oc_vars, oc) = nets(space, OptionCritic::Dac, seed);
        let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
        let (ppo_mb, _, dac_mb) = batches(&ppo, &mut rng);
        perturb_shared(&ppo_vars, &oc_vars, seed + 7);
        let want = ppo_loss(&ppo, &ppo_mb, &COEFS).unwrap();
        assert!(
            want.stats.clipfrac > 0.0 && want.stats.clipfrac < 1.0,
            "clipfrac {}",
            want.stats.clipfrac
        );
        let terms = dac_terms(&oc, &dac_mb, &COEFS).unwrap();
        compare_outputs(&terms.low, &want);
        same_grads(&oc_vars, &terms.low.loss, &ppo_vars, &want.loss, &["policy.", "value."]);
        // The high MDP's policy is identically 1: its surrogate gives no gradient anywhere.
        let g = terms.high_policy.backward().unwrap();
        for (name, var) in sorted_vars(&oc_vars).unwrap() {
            let m = g.get(var.as_tensor()).map_or(0.0, |t| max_abs(&v1(t)));
            assert!(m == 0.0, "the high surrogate moves {name} by {m}");
        }
        // The whole DAC loss: PPO's gradient on the sub-policy (the high value loss only adds
        // to value.*).
        let full = dac_loss(&oc, &dac_mb, &COEFS).unwrap();
        same_grads(&oc_vars, &full.loss, &ppo_vars, &want.loss, &["policy.", "log_std"]);
    }
}
