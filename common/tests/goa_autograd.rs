//! docs/testing.md (eqs. 41-44): the GOA is the autograd gradient of the SOAP surrogate through the ζ recursion.
//!
//! On random short trajectories of a (perturbed, f64) option policy, with random advantages A
//! held constant, candle autograd differentiates
//! `S(Θ) = Σ_t sg(c_t)·α_t(Θ)`, `c_t = Σ_z A_t[z] ζ_t[z] / α_t`,
//! where `ζ_{t+1} = Σ_z ζ_t[z] p_Θ(a_t, ·|s_t, z) / α_t` is rebuilt from the model's joint option
//! policy (ζ_0 uniform, reset to uniform after a done step). Independently, `option_math::goa`
//! gives G from the same ζ, α, π, ψ values, and autograd differentiates
//! `Σ_t Σ_{z,z'} sg(W_t[z,z'])·p_Θ(a_t, z'|s_t, z)` with `W_t[z,z'] = G_t[z'] ζ_t[z] / α_t`.
//! The two gradients must agree for every parameter.

use soap_common::candle_core::{DType, Device, Tensor};
use soap_common::candle_nn::VarMap;
use soap_common::model::{OptionPolicy, PolicySpec};
use soap_common::option_math::{goa, zeta_forward_owned, StreamInputs};
use soap_envs::Space;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

fn v1(t: &Tensor) -> Vec<f64> {
    t.flatten_all().unwrap().to_vec1::<f64>().unwrap()
}

fn randn(rng: &mut ChaCha8Rng, len: usize, scale: f64) -> Vec<f64> {
    (0..len).map(|_| scale * rng.sample::<f64, _>(StandardNormal)).collect()
}

/// Moves every parameter away from the near-symmetric initialisation so options differ.
fn perturb(varmap: &VarMap, rng: &mut ChaCha8Rng) {
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let noise = Tensor::from_vec(randn(rng, var.elem_count(), 0.4), var.dims(), &Device::Cpu).unwrap();
        var.set(&var.as_tensor().add(&noise).unwrap()).unwrap();
    }
}

/// One random trajectory: raw observations, actions (as the model's tensor) and done flags
/// with at least one episode end strictly inside the stream.
struct Trajectory {
    obs: Tensor,
    actions: Tensor,
    done: Vec<bool>,
}

fn trajectory(spec: &PolicySpec, t_len: usize, rng: &mut ChaCha8Rng) -> Trajectory {
    let obs = match &spec.obs_space {
        Space::Discrete(k) => (0..t_len).map(|_| rng.random_range(0..*k) as f32).collect::<Vec<_>>(),
        Space::Box { low, .. } => (0..t_len * low.len())
            .map(|_| rng.sample::<f32, _>(StandardNormal))
            .collect(),
    };
    let obs = Tensor::from_vec(obs, (t_len, spec.raw_obs_dim()), &Device::Cpu).unwrap();
    let actions = match &spec.action_space {
        Space::Discrete(k) => Tensor::from_vec(
            (0..t_len).map(|_| rng.random_range(0..*k as u32)).collect::<Vec<_>>(),
            t_len,
            &Device::Cpu,
        )
        .unwrap(),
        Space::Box { low, .. } => {
            Tensor::from_vec(randn(rng, t_len * low.len(), 0.7), (t_len, low.len()), &Device::Cpu).unwrap()
        }
    };
    let mut done: Vec<bool> = (0..t_len).map(|_| rng.random_bool(0.15)).collect();
    done[rng.random_range(2..t_len - 2)] = true;
    Trajectory { obs, actions, done }
}

/// Per-parameter gradients, flattened, in sorted-name order.
type Grads = Vec<Vec<f64>>;

/// ∇S by autograd through the ζ recursion; also returns the ζ (T×n) and α (T) values, and
/// the gradient of the same surrogate with ζ frozen (no temporal propagation).
fn autograd_through_zeta(
    model: &OptionPolicy,
    varmap: &VarMap,
    traj: &Trajectory,
    adv: &[f64],
) -> (Grads, Grads, Vec<f64>, Vec<f64>) {
    let n = model.spec().n_options;
    let feats = model.features(&traj.obs).unwrap();
    let (p, _, _) = model.joint(&feats, &traj.actions).unwrap();
    let uniform = Tensor::full(1.0 / n as f64, (1, n), &Device::Cpu).unwrap();
    let mut zeta = uniform.clone();
    let (mut zetas, mut alphas) = (Vec::new(), Vec::new());
    let mut surrogate = Tensor::zeros((), DType::F64, &Device::Cpu).unwrap();
    let mut frozen = Tensor::zeros((), DType::F64, &Device::Cpu).unwrap();
    for (t, &done) in traj.done.iter().enumerate() {
        let joint_t = zeta.matmul(&p.get(t).unwrap()).unwrap(); // (1, n): Σ_z ζ[z] P[z, ·]
        let alpha_t = joint_t.sum_all().unwrap();
        let zeta_values = v1(&zeta);
        let alpha_value = alpha_t.to_scalar::<f64>().unwrap();
        let c_t = (0..n).map(|z| adv[t * n + z] * zeta_values[z]).sum::<f64>() / alpha_value;
        surrogate = surrogate.add(&alpha_t.affine(c_t, 0.0).unwrap()).unwrap();
        // Same surrogate with ζ_t a constant: only the immediate term of the gradient.
        let frozen_alpha = zeta.detach().matmul(&p.get(t).unwrap()).unwrap().sum_all().unwrap();
        frozen = frozen.add(&frozen_alpha.affine(c_t, 0.0).unwrap()).unwrap();
        zetas.extend(zeta_values);
        alphas.push(alpha_value);
        zeta = if done {
            uniform.clone()
        } else {
            joint_t.broadcast_div(&alpha_t).unwrap()
        };
    }
    let grads = surrogate.backward().unwrap();
    let frozen_grads = frozen.backward().unwrap();
    let (mut g, mut g_frozen) = (Vec::new(), Vec::new());
    for var in sorted(varmap) {
        g.push(v1(grads
            .get(var.as_tensor())
            .expect("every parameter of p_Θ gets a gradient")));
        g_frozen.push(v1(frozen_grads.get(var.as_tensor()).unwrap()));
    }
    (g, g_frozen, zetas, alphas)
}

fn sorted(varmap: &VarMap) -> Vec<soap_common::candle_core::Var> {
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().filter(|k| !k.starts_with("value")).collect();
    names.sort();
    names.into_iter().map(|k| data[k].clone()).collect()
}

/// Largest |a − b| over all parameters, relative to the largest |a|.
fn rel_diff(a: &Grads, b: &Grads) -> f64 {
    let scale = a.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    let diff = a
        .iter()
        .flatten()
        .zip(b.iter().flatten())
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    diff / scale.max(1e-300)
}

fn check(spec: &PolicySpec, t_len: usize, seed: u64) {
    let n = spec.n_options;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let varmap = VarMap::new();
    let model = OptionPolicy::new_with_dtype(spec, &varmap, seed, DType::F64).unwrap();
    perturb(&varmap, &mut rng);
    let traj = trajectory(spec, t_len, &mut rng);
    let adv = randn(&mut rng, t_len * n, 1.0);

    let (grad_autograd, grad_frozen, zeta, alpha) = autograd_through_zeta(&model, &varmap, &traj, &adv);

    // The model's π and ψ as the recorded behaviour quantities of the stream.
    let feats = model.features(&traj.obs).unwrap();
    let (p, log_pi, _) = model.joint(&feats, &traj.actions).unwrap();
    let log_pi = v1(&log_pi);
    let psi = v1(&model.transition(&feats, &traj.actions).unwrap());

    // Independent check of the candle recursion against option_math's causal forward.
    let (zeta_ref, alpha_ref, _) = zeta_forward_owned(n, &vec![1.0 / n as f64; n], &log_pi, &psi, &traj.done);
    for (a, b) in zeta.iter().chain(&alpha).zip(zeta_ref.iter().chain(&alpha_ref)) {
        assert!((a - b).abs() < 1e-12 * (1.0 + b.abs()), "ζ/α recursion: {a} vs {b}");
    }

    let zeros = vec![0.0; t_len * n];
    let inp = StreamInputs {
        n,
        gamma: 0.99,
        gae_lambda: 0.95,
        zeta: &zeta,
        log_pi: &log_pi,
        psi: &psi,
        reward: &zeros[..t_len],
        done: &traj.done,
        value: &zeros,
        value_next: &zeros,
    };
    let mut g = vec![0.0; t_len * n];
    goa(&inp, &alpha, &adv, &mut g);
    let w: Vec<f64> = (0..t_len * n * n)
        .map(|i| {
            let (t, z, zp) = (i / (n * n), (i / n) % n, i % n);
            g[t * n + zp] * zeta[t * n + z] / alpha[t]
        })
        .collect();
    let w = Tensor::from_vec(w, (t_len, n, n), &Device::Cpu).unwrap();
    let grads = p.mul(&w).unwrap().sum_all().unwrap().backward().unwrap();
    let grad_goa: Grads = sorted(&varmap)
        .iter()
        .map(|v| v1(grads.get(v.as_tensor()).unwrap()))
        .collect();

    let err = rel_diff(&grad_autograd, &grad_goa);
    assert!(
        err < 1e-9,
        "n={n} T={t_len} seed={seed}: GOA gradient differs from autograd by {err:e} (relative)"
    );
    // The test must be able to fail: dropping the temporal propagation changes the gradient.
    let frozen_err = rel_diff(&grad_autograd, &grad_frozen);
    eprintln!("n={n} T={t_len} seed={seed}: GOA vs autograd {err:.2e}, frozen-ζ vs autograd {frozen_err:.2e}");
    assert!(
        frozen_err > 1e-3,
        "n={n} seed={seed}: propagation through ζ is negligible ({frozen_err:e}); the check is vacuous"
    );
}

#[test]
fn goa_matches_autograd() {
    let box_space = |d: usize| Space::Box {
        low: vec![-1.0; d],
        high: vec![1.0; d],
    };
    let mut cases = Vec::new();
    for (n, seed) in [(2usize, 1u64), (4, 2), (2, 3), (4, 4)] {
        cases.push((PolicySpec::new(n, box_space(3), Space::Discrete(3)), seed));
    }
    cases.push((PolicySpec::new(4, Space::Discrete(5), Space::Discrete(2)), 5));
    cases.push((PolicySpec::new(2, box_space(3), box_space(2)), 6));
    cases.push((PolicySpec::new(4, box_space(2), box_space(1)), 7));
    // rl-zoo's MuJoCo net: ReLU, PyTorch-default init, unequal trunks.
    let mut relu = PolicySpec::new(3, box_space(3), box_space(2));
    (relu.pi_hidden, relu.vf_hidden, relu.transition_hidden) = (vec![16, 12], vec![8], vec![10, 6]);
    (relu.activation, relu.ortho_init) = (soap_common::model::Activation::Relu, false);
    cases.push((relu, 8));
    for (spec, seed) in cases {
        let t_len = 6 + (seed as usize * 5) % 7;
        check(&spec, t_len, seed);
    }
}
