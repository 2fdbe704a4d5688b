//! The terms PPOC and DAC add to PPO (ARCHITECTURE.md §12.6), each against an independent
//! computation: PPOC's termination gradient against its closed form, DAC's high-MDP advantage
//! against the λ-return sum written out over a small hand-made stream.

mod support;

use soap_common::candle_core::{DType, Device, Tensor};
use soap_common::candle_nn::VarMap;
use soap_common::config::Algo;
use soap_common::env::Space;
use soap_common::loss::{ppoc_loss, LossCoefs, Minibatch};
use soap_common::model::option_critic::option_transition;
use soap_common::model::{OptionPolicy, PolicySpec, Termination};
use soap_common::optim::sorted_vars;
use soap_common::option_math::{StreamInputs, Targets};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use support::v64;

/// d L_PPOC / d b_β for the termination bias b_β: only `L_beta = mean(β(s)·Â)` depends on it
/// (the option policy and the sub-policies do not read β), so the gradient is
/// `mean_b σ'(·)·Â_b = mean_b β_b(1 − β_b)·Â_b`, with Â the normalised advantage of z_t.
#[test]
fn ppoc_termination_gradient_matches_closed_form() {
    let (n, b) = (3usize, 40usize);
    let obs_space = Space::Box {
        low: vec![-1.0; 4],
        high: vec![1.0; 4],
    };
    let mut spec = PolicySpec::new(n, obs_space, Space::Discrete(2));
    spec.with_transition = false;
    spec.option_critic = Some(Termination::Shared);
    let varmap = VarMap::new();
    let model = OptionPolicy::new_with_dtype(&spec, &varmap, 5, DType::F64).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut randn = |len: usize| -> Vec<f64> { (0..len).map(|_| rng.sample::<f64, _>(StandardNormal)).collect() };
    let dev = Device::Cpu;
    let obs = Tensor::from_vec(randn(b * 4), (b, 4), &dev).unwrap();
    let adv_all = randn(b * n);
    let zs: Vec<usize> = (0..b).map(|i| (i * 7 + 1) % n).collect();
    let zeta: Vec<f64> = (0..b * n).map(|k| if zs[k / n] == k % n { 1.0 } else { 0.0 }).collect();
    let feats = model.features(&obs).unwrap();
    let actions = Tensor::from_vec((0..b).map(|i| (i % 2) as u32).collect::<Vec<_>>(), b, &dev).unwrap();
    let (log_pi_old, _) = model.log_prob_entropy(&feats, &actions).unwrap();
    let mb = Minibatch {
        obs,
        actions,
        zeta: Tensor::from_vec(zeta, (b, n), &dev).unwrap(),
        alpha: Tensor::ones(b, DType::F64, &dev).unwrap(),
        log_pi_old: log_pi_old.detach(),
        psi_old: Tensor::ones((b, n, n), DType::F64, &dev).unwrap(),
        returns: Tensor::from_vec(randn(b * n), (b, n), &dev).unwrap(),
        values_old: Tensor::zeros((b, n), DType::F64, &dev).unwrap(),
        adv: Tensor::from_vec(adv_all.clone(), (b, n), &dev).unwrap(),
        joint: None,
        prev_option: None,
    };
    let coefs = LossCoefs::default();
    let grads = ppoc_loss(&model, &mb, &coefs).unwrap().loss.backward().unwrap();
    let named = sorted_vars(&varmap).unwrap();
    let bias = &named.iter().find(|(k, _)| k == "option.beta.bias").expect("β bias").1;
    let got = v64(grads.get(bias.as_tensor()).expect("β gets a gradient"))[0];

    // Independently: β from the heads, Â by hand (mean, unbiased std + 1e−8).
    let (_, beta) = model.option_critic(&feats).unwrap();
    let beta = v64(&beta);
    let taken: Vec<f64> = (0..b).map(|i| adv_all[i * n + zs[i]]).collect();
    let mean = taken.iter().sum::<f64>() / b as f64;
    let sd = (taken.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (b - 1) as f64).sqrt();
    let want = (0..b)
        .map(|i| beta[i] * (1.0 - beta[i]) * (taken[i] - mean) / (sd + 1e-8))
        .sum::<f64>()
        / b as f64;
    assert!(want.abs() > 1e-4, "vacuous: {want}");
    assert!((got - want).abs() < 1e-10, "dL/db_β {got} vs closed form {want}");
}

/// DAC's high-MDP advantage on a 6-step, 2-option stream with an episode end at t = 2 and a
/// chunk that starts mid-episode (z_{−1} = 1): A^H_t = Σ_k (γλ)^k δ^H_{t+k} up to the episode or
/// chunk end, with δ^H_t = r_t + γ·U(s_{t+1}, z_t) − U(s_t, z_{t−1}) and U built here from the
/// given β and π_Ω (U(s, none) = Σ π_Ω·V at a start).
#[test]
#[allow(clippy::needless_range_loop)] // t indexes several parallel per-step arrays
fn dac_high_advantage_matches_lambda_return_sum() {
    let (n, t_len) = (2usize, 6usize);
    let (gamma, lam) = (0.9f64, 0.8f64);
    let z = [0usize, 0, 1, 1, 0, 0];
    let done = [false, false, true, false, false, false];
    let terminated_at = 2; // terminated: U(s_3 of the old episode) = 0
    let omega = [
        [0.7, 0.3],
        [0.4, 0.6],
        [0.5, 0.5],
        [0.2, 0.8],
        [0.9, 0.1],
        [0.3, 0.7],
        [0.6, 0.4],
    ];
    let beta = [
        [0.1, 0.3],
        [0.2, 0.5],
        [0.6, 0.4],
        [0.3, 0.3],
        [0.5, 0.1],
        [0.2, 0.9],
        [0.4, 0.2],
    ];
    let v = [
        [1.0, 2.0],
        [0.5, -1.0],
        [3.0, 0.0],
        [-2.0, 1.5],
        [0.8, 0.2],
        [1.1, -0.4],
        [0.3, 0.9],
    ];
    let reward = [0.5, -0.2, 1.0, 0.0, 0.3, -0.7];
    let prev0 = Some(1usize);
    // Previous option per step: z_{t−1}, none after a done.
    let prev: Vec<Option<usize>> = (0..t_len)
        .map(|t| match t {
            0 => prev0,
            _ if done[t - 1] => None,
            _ => Some(z[t - 1]),
        })
        .collect();
    let h = |s: usize, start: bool| {
        let mut out = vec![0.0f32; n * n];
        let (w, bt) = (omega[s].map(|x| x as f32), beta[s].map(|x| x as f32));
        option_transition(&w, &bt, start, &mut out);
        out
    };
    // U(s, p) = Σ_z' π_H(z'|s, p)·V(s, z'), written out.
    let u = |s: usize, p: Option<usize>| -> f64 {
        (0..n)
            .map(|zp| {
                let pi_h = match p {
                    None => omega[s][zp],
                    Some(p) => {
                        let stay = if zp == p { 1.0 - beta[s][p] } else { 0.0 };
                        stay + beta[s][p] * omega[s][zp]
                    }
                };
                pi_h * v[s][zp]
            })
            .sum()
    };
    // The stream as the actor records it: Ψ_t = H_t (start rows π_Ω), Vnext_t[z] = U(s', z)
    // (the fresh episode's s' after a truncation would use a start; here: terminated → 0).
    let mut psi = Vec::new();
    let mut value_next = Vec::new();
    for t in 0..t_len {
        psi.extend(h(t, prev[t].is_none()));
        for zz in 0..n {
            value_next.push(if t == terminated_at { 0.0 } else { u(t + 1, Some(zz)) });
        }
    }
    let psi: Vec<f64> = psi.into_iter().map(f64::from).collect();
    let zeta: Vec<f64> = (0..t_len * n)
        .map(|k| if z[k / n] == k % n { 1.0 } else { 0.0 })
        .collect();
    let value: Vec<f64> = (0..t_len).flat_map(|t| v[t]).collect();
    let log_pi = vec![-0.5; t_len * n];
    let inp = StreamInputs {
        n,
        gamma,
        gae_lambda: lam,
        zeta: &zeta,
        log_pi: &log_pi,
        psi: &psi,
        reward: &reward,
        done: &done,
        value: &value,
        value_next: &value_next,
    };
    let mut targets = Targets::<f64>::default();
    let state0 = [0.0, 1.0];
    targets.compute_with_state0(Algo::Dac, &[inp], &state0);

    let delta: Vec<f64> = (0..t_len)
        .map(|t| {
            let next = if t == terminated_at { 0.0 } else { u(t + 1, Some(z[t])) };
            reward[t] + gamma * next - u(t, prev[t])
        })
        .collect();
    for t in 0..t_len {
        let mut want = 0.0;
        for k in t..t_len {
            want += (gamma * lam).powi((k - t) as i32) * delta[k];
            if done[k] {
                break;
            }
        }
        let got = targets.dac_high[2 * t];
        assert!((got - want).abs() < 1e-5, "A^H_{t}: {got} vs {want}");
        let ret = targets.dac_high[2 * t + 1];
        assert!((ret - (want + u(t, prev[t]))).abs() < 1e-5, "R^H_{t}");
    }
    // z_{t−1} as the learner reconstructs it (zeros after the done).
    assert_eq!(
        &targets.prev_option[..],
        &[0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0]
    );
}
