//! The terms PPOC and DAC add to PPO (docs/comparison-algorithms.md, "Option-critic tests"), each against an
//! independent
//! computation: the authors' PPOC loss and its gradients on β, π_Ω and the value head against
//! the formula and its closed-form derivatives, the soap-rl variant's termination and
//! option-policy gradients against theirs, DAC's high-MDP advantage against the λ-return sum
//! written out over a small hand-made stream.

mod support;

use soap_common::algo::ppoc::ppoc_loss;
use soap_common::candle_core::{DType, Device, Tensor};
use soap_common::candle_nn::VarMap;
use soap_common::loss::{LossCoefs, Minibatch, PpocBaseline, PpocVariant};
use soap_common::model::option_critic::option_transition;
use soap_common::model::{OptionCritic, OptionPolicy, PolicySpec};
use soap_common::optim::sorted_vars;
use soap_common::option_math::{Backward, StreamInputs, Targets};
use soap_envs::Space;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use support::v64;

/// A PPOC net (3 options, f64) with the heads of `kind` and a 40-sample minibatch with random
/// advantages, returns and old values, z_t = (7i + 1) mod 3, and z_{t−1} = (5i + 2) mod 3 except
/// at every fourth sample, which starts an episode (all zeros).
struct PpocCase {
    model: OptionPolicy,
    varmap: VarMap,
    mb: Minibatch,
    n: usize,
    zs: Vec<usize>,
    prev: Vec<f64>,
    adv: Vec<f64>,
    returns: Vec<f64>,
    values_old: Vec<f64>,
}

fn ppoc_case(kind: OptionCritic) -> PpocCase {
    let (n, b) = (3usize, 40usize);
    let obs_space = Space::Box {
        low: vec![-1.0; 4],
        high: vec![1.0; 4],
    };
    let mut spec = PolicySpec::new(n, obs_space, Space::Discrete(2));
    spec.with_transition = false;
    spec.option_critic = Some(kind);
    let varmap = VarMap::new();
    let model = OptionPolicy::new_with_dtype(&spec, &varmap, 5, DType::F64).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut randn = |len: usize| -> Vec<f64> { (0..len).map(|_| rng.sample::<f64, _>(StandardNormal)).collect() };
    let dev = Device::Cpu;
    let obs = Tensor::from_vec(randn(b * 4), (b, 4), &dev).unwrap();
    let (adv, returns, values_old) = (randn(b * n), randn(b * n), randn(b * n));
    let zs: Vec<usize> = (0..b).map(|i| (i * 7 + 1) % n).collect();
    let zeta: Vec<f64> = (0..b * n).map(|k| if zs[k / n] == k % n { 1.0 } else { 0.0 }).collect();
    let prev: Vec<f64> = (0..b * n)
        .map(|k| (k / n % 4 != 0 && (k / n * 5 + 2) % n == k % n) as u8 as f64)
        .collect();
    let feats = model.features(&obs).unwrap();
    let actions = Tensor::from_vec((0..b).map(|i| (i % 2) as u32).collect::<Vec<_>>(), b, &dev).unwrap();
    let (log_pi_old, _) = model.log_prob_entropy(&feats, &actions).unwrap();
    let t = |v: &[f64]| Tensor::from_vec(v.to_vec(), (b, n), &dev).unwrap();
    let mb = Minibatch {
        obs,
        actions,
        zeta: t(&zeta),
        alpha: Tensor::ones(b, DType::F64, &dev).unwrap(),
        log_pi_old: log_pi_old.detach(),
        psi_old: Tensor::ones((b, n, n), DType::F64, &dev).unwrap(),
        returns: t(&returns),
        values_old: t(&values_old),
        adv: t(&adv),
        joint: None,
        prev_option: Some(t(&prev)),
    };
    PpocCase {
        model,
        varmap,
        mb,
        n,
        zs,
        prev,
        adv,
        returns,
        values_old,
    }
}

impl PpocCase {
    /// dL/dp of the parameter named `name` under `coefs`.
    fn grad(&self, name: &str, coefs: &LossCoefs) -> Vec<f64> {
        let grads = ppoc_loss(&self.model, &self.mb, coefs)
            .unwrap()
            .loss
            .backward()
            .unwrap();
        let named = sorted_vars(&self.varmap).unwrap();
        let var = &named.iter().find(|(k, _)| k == name).expect(name).1;
        v64(grads.get(var.as_tensor()).expect("the parameter gets a gradient"))
    }

    /// x / (unbiased std(x) + 1e−8), re-centred first when `centre`.
    fn scaled(x: &[f64], centre: bool) -> Vec<f64> {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let sd = (x.iter().map(|a| (a - m).powi(2)).sum::<f64>() / (x.len() - 1) as f64).sqrt();
        x.iter()
            .map(|a| (a - if centre { m } else { 0.0 }) / (sd + 1e-8))
            .collect()
    }

    /// Â: the taken option's advantage, normalised over the minibatch.
    fn adv_hat(&self) -> Vec<f64> {
        let taken: Vec<f64> = self
            .zs
            .iter()
            .enumerate()
            .map(|(i, &z)| self.adv[i * self.n + z])
            .collect();
        Self::scaled(&taken, true)
    }
}

/// The soap-rl variant's coefficients with the option-policy baseline `baseline`.
fn variant_coefs(ppoc_baseline: PpocBaseline) -> LossCoefs {
    LossCoefs {
        ppoc_variant: PpocVariant::SoapRl,
        ppoc_baseline,
        ..LossCoefs::default()
    }
}

/// The authors' PPOC (`algo::ppoc::loss`): the loss value against its formula written out here, and
/// the gradients on the termination bias, the option-policy bias and the value-head bias against
/// their closed forms. With ω = π_Ω(·|s), β_p = Σ_k p_k·β(s, k), V_Ω = Σ_k ω_k·Q_k and
/// D = Q_p − V_Ω + 0.01 (Q, ω and β the current network's; p = z_{t−1}, zeros at a start):
/// - dL/db_β[k] = mean p_k·β_k(1 − β_k)·D;
/// - dL/db_Ω[k] = −mean (1[k = z] − ω_k)·Â − mean β_p·ω_k·(Q_k − V_Ω) + 0.01·mean ω_k·(log ω_k + H(ω)),
///   the option policy, the termination through V_Ω, and the entropy bonus;
/// - dL/db_V[k] = 0.5·mean 2·(Q_z − R_z)·1[k = z] + mean β_p·(p_k − ω_k), the value loss and the
///   termination through Q (the authors do not detach it).
#[test]
fn ppoc_authors_loss_and_gradients_match_closed_forms() {
    let case = ppoc_case(OptionCritic::Ppoc);
    let (n, b) = (case.n, case.zs.len());
    let coefs = LossCoefs::default();
    assert_eq!(
        coefs.ppoc_variant,
        PpocVariant::Authors,
        "the default PPOC is the authors'"
    );
    let feats = case.model.features(&case.mb.obs).unwrap();
    let (log_omega, beta) = case.model.option_critic(&feats).unwrap();
    let (log_omega, beta, q) = (v64(&log_omega), v64(&beta), v64(&case.model.values(&feats).unwrap()));
    let adv = case.adv_hat();
    let mean = |f: &dyn Fn(usize) -> f64| (0..b).map(f).sum::<f64>() / b as f64;
    let omega = |i: usize, k: usize| log_omega[i * n + k].exp();
    let entropy = |i: usize| -(0..n).map(|k| omega(i, k) * log_omega[i * n + k]).sum::<f64>();
    let v_omega = |i: usize| (0..n).map(|k| omega(i, k) * q[i * n + k]).sum::<f64>();
    let p = |i: usize, k: usize| case.prev[i * n + k];
    let beta_p = |i: usize| (0..n).map(|k| p(i, k) * beta[i * n + k]).sum::<f64>();
    let d = |i: usize| (0..n).map(|k| p(i, k) * q[i * n + k]).sum::<f64>() - v_omega(i) + 0.01;
    let z = |i: usize| case.zs[i];

    // The loss: L_pi (ratio 1: the behaviour is the current net) + 0.5·L_v + L_beta + L_omega − 0.01·H.
    let want = mean(&|i| -adv[i])
        + 0.5 * mean(&|i| (case.returns[i * n + z(i)] - q[i * n + z(i)]).powi(2))
        + mean(&|i| beta_p(i) * d(i))
        + mean(&|i| -log_omega[i * n + z(i)] * adv[i])
        - 0.01 * mean(&entropy);
    let got = ppoc_loss(&case.model, &case.mb, &coefs)
        .unwrap()
        .loss
        .to_scalar::<f64>()
        .unwrap();
    assert!((got - want).abs() < 1e-10, "L {got} vs the formula {want}");

    let close = |got: &[f64], want: &[f64], what: &str| {
        assert!(want.iter().any(|w| w.abs() > 1e-4), "vacuous {what}: {want:?}");
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-10, "{what}: {got:?} vs closed form {want:?}");
        }
    };
    let d_beta: Vec<f64> = (0..n)
        .map(|k| mean(&|i| p(i, k) * beta[i * n + k] * (1.0 - beta[i * n + k]) * d(i)))
        .collect();
    close(&case.grad("option.beta.bias", &coefs), &d_beta, "dL/db_β");
    let d_omega: Vec<f64> = (0..n)
        .map(|k| {
            -mean(&|i| ((k == z(i)) as u8 as f64 - omega(i, k)) * adv[i])
                - mean(&|i| beta_p(i) * omega(i, k) * (q[i * n + k] - v_omega(i)))
                + 0.01 * mean(&|i| omega(i, k) * (log_omega[i * n + k] + entropy(i)))
        })
        .collect();
    close(&case.grad("option.policy.bias", &coefs), &d_omega, "dL/db_Ω");
    let d_value: Vec<f64> = (0..n)
        .map(|k| {
            0.5 * mean(&|i| 2.0 * (q[i * n + k] - case.returns[i * n + k]) * (k == z(i)) as u8 as f64)
                + mean(&|i| beta_p(i) * (p(i, k) - omega(i, k)))
        })
        .collect();
    close(&case.grad("value.head.bias", &coefs), &d_value, "dL/db_V");
}

/// d L_PPOC / d b_β of the soap-rl variant's one termination bias b_β: only
/// `L_beta = mean(β(s)·Â)` depends on it (the option policy and the sub-policies do not read β),
/// so the gradient is `mean_b σ'(·)·Â_b = mean_b β_b(1 − β_b)·Â_b`, with Â the normalised
/// advantage of z_t.
#[test]
fn ppoc_termination_gradient_matches_closed_form() {
    let case = ppoc_case(OptionCritic::PpocSharedBeta);
    let got = case.grad("option.beta.bias", &variant_coefs(PpocBaseline::State))[0];
    // Independently: β from the heads, Â by hand (mean, unbiased std + 1e−8).
    let (_, beta) = case
        .model
        .option_critic(&case.model.features(&case.mb.obs).unwrap())
        .unwrap();
    let beta = v64(&beta);
    let adv = case.adv_hat();
    let want = (0..beta.len()).map(|i| beta[i] * (1.0 - beta[i]) * adv[i]).sum::<f64>() / beta.len() as f64;
    assert!(want.abs() > 1e-4, "vacuous: {want}");
    assert!((got - want).abs() < 1e-10, "dL/db_β {got} vs closed form {want}");
}

/// d L_PPOC / d b_Ω for the soap-rl variant's option-policy bias: only
/// `L_omega = −mean(log π_Ω(z_t|s)·Â_Ω)`
/// reads it, and d log π_Ω(z|s)/d b_k = 1[k = z] − π_Ω(k|s), so the gradient is
/// `−mean_b (1[k = z_b] − π_b(k))·Â_Ω,b`. With the default `state` baseline
/// Â_Ω = (Q[z_t] − Σ_k π_Ω(k|s)·V_old(s, k)) / std (not re-centred, and the baseline carries no
/// gradient); with `option` it is the normalised Â of the other terms. And the reason for the
/// default: where the critic is exact for the taken option (Q[z_t] = V_old(s, z_t)), the
/// `option` baseline gives π_Ω no gradient, the `state` one still moves it toward the option
/// worth more than V_Ω.
#[test]
fn ppoc_option_policy_gradient_matches_closed_form() {
    let mut case = ppoc_case(OptionCritic::PpocSharedBeta);
    let (n, b) = (case.n, case.zs.len());
    let (log_omega, _) = case
        .model
        .option_critic(&case.model.features(&case.mb.obs).unwrap())
        .unwrap();
    let omega: Vec<f64> = v64(&log_omega).iter().map(|l| l.exp()).collect();
    let closed_form = |adv_omega: &[f64]| -> Vec<f64> {
        (0..n)
            .map(|k| {
                -(0..b)
                    .map(|i| ((k == case.zs[i]) as u8 as f64 - omega[i * n + k]) * adv_omega[i])
                    .sum::<f64>()
                    / b as f64
            })
            .collect()
    };
    let state_adv = |returns: &[f64], values: &[f64]| -> Vec<f64> {
        let raw: Vec<f64> = (0..b)
            .map(|i| returns[i * n + case.zs[i]] - (0..n).map(|k| omega[i * n + k] * values[i * n + k]).sum::<f64>())
            .collect();
        PpocCase::scaled(&raw, false)
    };
    let coefs = variant_coefs;
    let close = |got: &[f64], want: &[f64], what: &str| {
        assert!(want.iter().any(|w| w.abs() > 1e-4), "vacuous {what}: {want:?}");
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() < 1e-10, "{what}: dL/db_Ω {got:?} vs closed form {want:?}");
        }
    };
    let name = "option.policy.bias";
    let want = closed_form(&state_adv(&case.returns, &case.values_old));
    close(&case.grad(name, &coefs(PpocBaseline::State)), &want, "state");
    close(
        &case.grad(name, &coefs(PpocBaseline::Option)),
        &closed_form(&case.adv_hat()),
        "option",
    );

    // An exact critic for the taken option: Q[z_t] = V_old(s, z_t), so A[z_t] = 0.
    for (i, &z) in case.zs.iter().enumerate() {
        case.returns[i * n + z] = case.values_old[i * n + z];
        case.adv[i * n + z] = 0.0;
    }
    let dev = Device::Cpu;
    case.mb.returns = Tensor::from_vec(case.returns.clone(), (b, n), &dev).unwrap();
    case.mb.adv = Tensor::from_vec(case.adv.clone(), (b, n), &dev).unwrap();
    let none = case.grad(name, &coefs(PpocBaseline::Option));
    assert!(
        none.iter().all(|g| g.abs() < 1e-12),
        "option baseline, exact critic: {none:?}"
    );
    let want = closed_form(&state_adv(&case.returns, &case.values_old));
    close(
        &case.grad(name, &coefs(PpocBaseline::State)),
        &want,
        "state, exact critic",
    );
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
    targets.compute_with_state0(Backward::TwoMdps, &[inp], &state0);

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
