//! Model tests: initialisation gains, π_ψ structure, Gaussian log-probabilities against the
//! closed form, and the f32 inference mirror against the candle model.

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::activation::Activation;
use super::{ActOut, InferenceNet, OptionPolicy, PolicySpec};
use soap_envs::Space;

fn corridor_spec() -> PolicySpec {
    PolicySpec::new(4, Space::Discrete(5), Space::Discrete(2))
}

fn continuous_spec() -> PolicySpec {
    let bounds = |d: usize| Space::Box {
        low: vec![-1.0; d],
        high: vec![1.0; d],
    };
    PolicySpec::new(3, bounds(4), bounds(2))
}

fn param(varmap: &VarMap, name: &str) -> Tensor {
    varmap.data().lock().unwrap()[name].as_tensor().clone()
}

/// Adds N(0, scale²) noise to every parameter so tests do not sit at the symmetric init.
fn perturb(varmap: &VarMap, scale: f64, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    for name in names {
        let var = &data[name];
        let noise: Vec<f64> = (0..var.elem_count())
            .map(|_| scale * rng.sample::<f64, _>(StandardNormal))
            .collect();
        let noise = Tensor::from_vec(noise, var.shape(), &Device::Cpu)
            .unwrap()
            .to_dtype(var.dtype())
            .unwrap();
        var.set(&var.as_tensor().add(&noise).unwrap()).unwrap();
    }
}

fn random_obs(spec: &PolicySpec, batch: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
    match &spec.obs_space {
        Space::Discrete(k) => (0..batch).map(|_| rng.random_range(0..*k) as f32).collect(),
        // Pixel values for an image policy.
        Space::Box { low, .. } if spec.features != super::Features::Flatten => (0..batch * low.len())
            .map(|_| rng.random_range(0..=255u8) as f32)
            .collect(),
        Space::Box { low, .. } => (0..batch * low.len())
            .map(|_| rng.sample::<f32, _>(StandardNormal))
            .collect(),
    }
}

fn random_actions(spec: &PolicySpec, batch: usize, rng: &mut ChaCha8Rng) -> Vec<f32> {
    match &spec.action_space {
        Space::Discrete(k) => (0..batch).map(|_| rng.random_range(0..*k) as f32).collect(),
        Space::Box { low, .. } => (0..batch * low.len())
            .map(|_| rng.sample::<f32, _>(StandardNormal))
            .collect(),
    }
}

/// Raw f32 actions as the tensor the candle model expects (u32 indices or (B, dim) f32).
fn action_tensor(spec: &PolicySpec, actions: &[f32]) -> Tensor {
    match &spec.action_space {
        Space::Discrete(_) => Tensor::from_vec(
            actions.iter().map(|&a| a as u32).collect::<Vec<_>>(),
            actions.len(),
            &Device::Cpu,
        )
        .unwrap(),
        Space::Box { low, .. } => {
            Tensor::from_vec(actions.to_vec(), (actions.len() / low.len(), low.len()), &Device::Cpu).unwrap()
        }
    }
}

fn flat(t: &Tensor) -> Vec<f32> {
    t.to_dtype(DType::F32)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
}

fn assert_close(got: &[f32], want: &[f32], tol: f32, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: lengths");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!((g - w).abs() <= tol * (1.0 + w.abs()), "{what}[{i}]: {g} vs {w}");
    }
}

/// `M·Mᵀ` for a row-major matrix.
fn gram(m: &[Vec<f32>]) -> Vec<Vec<f64>> {
    m.iter()
        .map(|a| {
            m.iter()
                .map(|b| a.iter().zip(b).map(|(x, y)| f64::from(*x) * f64::from(*y)).sum())
                .collect()
        })
        .collect()
}

fn assert_gram_is(m: &[Vec<f32>], gain: f64, what: &str) {
    for (i, row) in gram(m).iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            let want = if i == j { gain * gain } else { 0.0 };
            assert!(
                (v - want).abs() < 1e-5 * (1.0 + gain * gain),
                "{what} gram[{i},{j}] = {v}, want {want}"
            );
        }
    }
}

fn transpose(m: &[Vec<f32>]) -> Vec<Vec<f32>> {
    (0..m[0].len()).map(|j| m.iter().map(|r| r[j]).collect()).collect()
}

#[test]
fn init_uses_orthogonal_gains_and_zero_biases() {
    let varmap = VarMap::new();
    OptionPolicy::new(&corridor_spec(), &varmap, 0).unwrap();
    // Tall (64 × 5) first trunk layer: orthonormal columns with gain √2.
    let w0 = param(&varmap, "policy.trunk.0.weight").to_vec2::<f32>().unwrap();
    assert_gram_is(&transpose(&w0), std::f64::consts::SQRT_2, "policy.trunk.0");
    let w1 = param(&varmap, "value.trunk.1.weight").to_vec2::<f32>().unwrap();
    assert_gram_is(&w1, std::f64::consts::SQRT_2, "value.trunk.1");
    // Wide heads: orthonormal rows with gains 0.01 (action) and 1 (value, transition).
    for (name, gain) in [("policy.head", 0.01), ("value.head", 1.0), ("transition.logits", 1.0)] {
        let w = param(&varmap, &format!("{name}.weight")).to_vec2::<f32>().unwrap();
        assert_gram_is(&w, gain, name);
    }
    let data = varmap.data().lock().unwrap();
    for (name, var) in data.iter().filter(|(k, _)| k.ends_with(".bias")) {
        assert!(flat(var.as_tensor()).iter().all(|&b| b == 0.0), "{name} not zero");
    }
    assert!(data.contains_key("transition.mixer.1.weight") && data.contains_key("transition.gate.weight"));
}

/// `model.action_head_gain` is the action head's orthogonal gain (rows of norm `gain`), for a
/// config too: `TrainConfig::policy_spec` carries it, and the other layers keep SB3's gains.
#[test]
fn action_head_gain_sets_only_the_action_head() {
    let config = crate::config::ConfigLayers::new()
        .flag("env", "corridor-l20")
        .flag("algo", "soap")
        .set("model.action_head_gain=0.5")
        .unwrap()
        .build()
        .unwrap();
    let spec = config.policy_spec(Space::Discrete(5), Space::Discrete(2), None);
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 0).unwrap();
    for (name, gain) in [("policy.head", 0.5), ("value.head", 1.0), ("transition.logits", 1.0)] {
        let w = param(&varmap, &format!("{name}.weight")).to_vec2::<f32>().unwrap();
        assert_gram_is(&w, gain, name);
    }
    let mut bad = spec.clone();
    bad.action_head_gain = 0.0;
    assert!(OptionPolicy::new(&bad, &VarMap::new(), 0).is_err());
}

#[test]
fn features_one_hot_discrete_observations() {
    let varmap = VarMap::new();
    let model = OptionPolicy::new(&corridor_spec(), &varmap, 0).unwrap();
    let obs = Tensor::new(&[[3f32], [0.], [4.]], &Device::Cpu).unwrap();
    let feats = model.features(&obs).unwrap().to_vec2::<f32>().unwrap();
    assert_eq!(
        feats,
        vec![
            vec![0., 0., 0., 1., 0.],
            vec![1., 0., 0., 0., 0.],
            vec![0., 0., 0., 0., 1.]
        ]
    );
}

#[test]
fn psi_rows_sum_to_one_and_closed_gate_is_identity() {
    for spec in [corridor_spec(), continuous_spec()] {
        let varmap = VarMap::new();
        let model = OptionPolicy::new(&spec, &varmap, 1).unwrap();
        perturb(&varmap, 0.3, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let batch = 6;
        let obs = Tensor::from_vec(
            random_obs(&spec, batch, &mut rng),
            (batch, spec.raw_obs_dim()),
            &Device::Cpu,
        )
        .unwrap();
        let actions = action_tensor(&spec, &random_actions(&spec, batch, &mut rng));
        let feats = model.features(&obs).unwrap();
        let psi = model.transition(&feats, &actions).unwrap().to_vec3::<f32>().unwrap();
        let n = spec.n_options;
        let mut off_diagonal = 0.0f32;
        for block in &psi {
            for (z, row) in block.iter().enumerate() {
                assert!(
                    (row.iter().sum::<f32>() - 1.0).abs() < 1e-5,
                    "row sums to {}",
                    row.iter().sum::<f32>()
                );
                assert!(row.iter().all(|&p| p > 0.0));
                off_diagonal += row
                    .iter()
                    .enumerate()
                    .filter(|(zp, _)| *zp != z)
                    .map(|(_, p)| p)
                    .sum::<f32>();
            }
        }
        assert!(off_diagonal > 0.1, "an open gate must switch options sometimes");
        // Close the gate: σ(−40 − 1) ≈ 0 gives π_ψ ≈ I.
        let gate_bias = varmap.data().lock().unwrap()["transition.gate.bias"].clone();
        gate_bias.set(&Tensor::new(&[-40f32], &Device::Cpu).unwrap()).unwrap();
        let gate_w = varmap.data().lock().unwrap()["transition.gate.weight"].clone();
        gate_w.set(&gate_w.zeros_like().unwrap()).unwrap();
        let psi = model.transition(&feats, &actions).unwrap().to_vec3::<f32>().unwrap();
        for block in &psi {
            for (z, row) in block.iter().enumerate() {
                for (zp, p) in row.iter().enumerate() {
                    let want = if z == zp { 1.0 } else { 0.0 };
                    assert!((p - want).abs() < 1e-6, "psi[{z},{zp}] = {p} with n = {n}");
                }
            }
        }
    }
}

#[test]
fn no_transition_model_means_identity() {
    let mut spec = corridor_spec();
    spec.with_transition = false;
    let varmap = VarMap::new();
    let model = OptionPolicy::new(&spec, &varmap, 0).unwrap();
    assert!(!varmap
        .data()
        .lock()
        .unwrap()
        .keys()
        .any(|k| k.starts_with("transition")));
    let feats = model
        .features(&Tensor::new(&[[1f32], [2.]], &Device::Cpu).unwrap())
        .unwrap();
    let psi = model
        .transition(&feats, &Tensor::new(&[0u32, 1], &Device::Cpu).unwrap())
        .unwrap();
    let eye = Tensor::eye(4, DType::F32, &Device::Cpu)
        .unwrap()
        .to_vec2::<f32>()
        .unwrap();
    assert_eq!(psi.to_vec3::<f32>().unwrap(), vec![eye.clone(), eye]);
}

#[test]
fn gaussian_log_prob_and_entropy_match_closed_form() {
    let spec = continuous_spec();
    let varmap = VarMap::new();
    let model = OptionPolicy::new_with_dtype(&spec, &varmap, 4, DType::F64).unwrap();
    perturb(&varmap, 0.5, 5);
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let obs = Tensor::from_vec(random_obs(&spec, 3, &mut rng), (3, 4), &Device::Cpu).unwrap();
    let actions = [0.3f32, -1.2, 0.0, 0.7, 2.0, -0.1];
    let feats = model.features(&obs).unwrap();
    let (lp, ent) = model.log_prob_entropy(&feats, &action_tensor(&spec, &actions)).unwrap();
    let means = model.action_dist(&feats).unwrap().to_vec3::<f64>().unwrap();
    let log_std = model.log_std().unwrap().to_vec2::<f64>().unwrap();
    let (lp, ent) = (lp.to_vec2::<f64>().unwrap(), ent.to_vec2::<f64>().unwrap());
    for b in 0..3 {
        for z in 0..3 {
            let mut want_lp = 0.0;
            let mut want_ent = 0.0;
            for d in 0..2 {
                let sigma = log_std[z][d].exp();
                let a = f64::from(actions[b * 2 + d]);
                let dens = (-(a - means[b][z][d]).powi(2) / (2.0 * sigma * sigma)).exp()
                    / (sigma * (2.0 * std::f64::consts::PI).sqrt());
                want_lp += dens.ln();
                want_ent += 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E * sigma * sigma).ln();
            }
            assert!((lp[b][z] - want_lp).abs() < 1e-10, "log_prob[{b},{z}]");
            assert!((ent[b][z] - want_ent).abs() < 1e-10, "entropy[{b},{z}]");
        }
    }
}

/// Candle forward vs the f32 mirror on random inputs, for a spec.
fn check_inference_mirror(spec: &PolicySpec, batch: usize) {
    let varmap = VarMap::new();
    let model = OptionPolicy::new(spec, &varmap, 8).unwrap();
    perturb(&varmap, 0.3, 9);
    let net = InferenceNet::from_varmap(spec, &varmap).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let mut out = ActOut::default();
    let mut psi = vec![0.0f32; batch * spec.n_options * spec.n_options];
    let mut psi_cached = psi.clone();
    for _round in 0..2 {
        let obs = random_obs(spec, batch, &mut rng);
        let actions = random_actions(spec, batch, &mut rng);
        net.act_step(&obs, &mut out).unwrap();
        net.transition_step(&obs, &actions, &mut psi).unwrap();
        net.transition_after_act(&out, &actions, &mut psi_cached).unwrap();
        let feats = model
            .features(&Tensor::from_vec(obs.clone(), (batch, spec.raw_obs_dim()), &Device::Cpu).unwrap())
            .unwrap();
        assert_eq!(out.batch, batch);
        // Behind a NatureCNN the heads read 512 features of magnitude ~10 (perturbed weights):
        // the mirror sums those 512-term f32 dot products in order, candle's GEMM in blocks, so
        // the two agree to 1e-4 relative there (1e-5 on the small MLP inputs).
        let tol = if spec.features == super::Features::Flatten {
            1e-5
        } else {
            1e-4
        };
        assert_close(&out.dist, &flat(&model.action_dist(&feats).unwrap()), tol, "dist");
        assert_close(&out.values, &flat(&model.values(&feats).unwrap()), tol, "values");
        let want_psi = flat(&model.transition(&feats, &action_tensor(spec, &actions)).unwrap());
        assert_close(&psi, &want_psi, tol, "psi");
        assert_close(&psi_cached, &want_psi, tol, "psi after act");
        if let Some(log_std) = model.log_std() {
            assert_close(&out.log_std, &flat(&log_std), 1e-6, "log_std");
        }
    }
}

#[test]
fn inference_net_matches_candle_discrete() {
    check_inference_mirror(&corridor_spec(), 7);
    check_inference_mirror(&corridor_spec(), 1);
}

#[test]
fn inference_net_matches_candle_continuous() {
    check_inference_mirror(&continuous_spec(), 5);
    let mut deep = continuous_spec();
    deep.transition_depth = 3;
    deep.pi_hidden = vec![32, 16, 8];
    deep.vf_hidden = vec![32, 16, 8];
    deep.transition_hidden = vec![32, 16, 8];
    check_inference_mirror(&deep, 2);
}

/// `spec` with unequal policy / value / transition trunks (different depths and last widths, so
/// a head wired to the wrong trunk fails on shapes), ReLU and PyTorch's default init.
fn rl_zoo_like(mut spec: PolicySpec) -> PolicySpec {
    spec.pi_hidden = vec![48, 40];
    spec.vf_hidden = vec![24];
    spec.transition_hidden = vec![16, 12, 20];
    spec.activation = Activation::Relu;
    spec.ortho_init = false;
    spec
}

/// SB3's CnnPolicy on a small image stack: a NatureCNN shared by every head, `net_arch = []`
/// (the heads read the 512 features), 6 discrete actions.
fn cnn_spec() -> PolicySpec {
    let shape = [2, 40, 36];
    let pixels = shape.iter().product::<usize>();
    let mut spec = PolicySpec::new(
        3,
        Space::Box {
            low: vec![0.0; pixels],
            high: vec![255.0; pixels],
        },
        Space::Discrete(6),
    );
    spec.features = super::Features::NatureCnn { shape };
    spec.pi_hidden = vec![];
    spec.vf_hidden = vec![];
    spec.transition_hidden = vec![];
    spec
}

#[test]
fn inference_net_matches_candle_nature_cnn() {
    let spec = cnn_spec();
    assert_eq!(spec.feature_dim(), 512);
    assert_eq!(
        (spec.pi_out(), spec.transition_out()),
        (512, 512),
        "empty trunks pass the features on"
    );
    check_inference_mirror(&spec, 3);
    check_inference_mirror(&spec, 1);
    let mut with_trunks = spec.clone();
    with_trunks.pi_hidden = vec![16];
    with_trunks.vf_hidden = vec![8, 8];
    check_inference_mirror(&with_trunks, 2);
    // The image must be the observation: a spec whose shape does not cover it is refused.
    let mut wrong = spec.clone();
    wrong.features = super::Features::NatureCnn { shape: [1, 40, 36] };
    assert!(wrong.validate().unwrap_err().to_string().contains("NatureCNN"));
}

/// A sample's action distribution and values behind a NatureCNN are the same bits whatever the
/// batch it is acted in (1, 4, 5 or 9 envs, one env's row at any place): an actor with part of
/// the envs acts as the learner's own collector does.
#[test]
fn nature_cnn_acting_does_not_depend_on_the_batch() {
    let spec = cnn_spec();
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 8).unwrap();
    perturb(&varmap, 0.3, 9);
    let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let all = random_obs(&spec, 9, &mut rng);
    let raw = spec.raw_obs_dim();
    let (mut full, mut part) = (ActOut::default(), ActOut::default());
    net.act_step(&all, &mut full).unwrap();
    let (d, v) = (full.dist.len() / 9, full.values.len() / 9);
    for (start, len) in [(0, 1), (4, 1), (1, 4), (3, 5), (8, 1)] {
        net.act_step(&all[start * raw..(start + len) * raw], &mut part).unwrap();
        assert_eq!(
            part.dist[..],
            full.dist[start * d..(start + len) * d],
            "dist of {start}..+{len}"
        );
        assert_eq!(
            part.values[..],
            full.values[start * v..(start + len) * v],
            "values of {start}..+{len}"
        );
    }
}

#[test]
fn inference_net_matches_candle_relu_unequal_widths() {
    for spec in [rl_zoo_like(corridor_spec()), rl_zoo_like(continuous_spec())] {
        check_inference_mirror(&spec, 6);
        check_inference_mirror(&spec, 1);
        // Each of the three changes on its own, with the others at their defaults.
        let mut relu_only = spec.clone();
        relu_only.pi_hidden = vec![64, 64];
        relu_only.vf_hidden = vec![64, 64];
        relu_only.transition_hidden = vec![64, 64];
        relu_only.ortho_init = true;
        check_inference_mirror(&relu_only, 3);
        let mut widths_only = spec.clone();
        widths_only.activation = Activation::Tanh;
        check_inference_mirror(&widths_only, 3);
    }
    // The ReLU mirror really is ReLU: some trunk units are exactly 0 and the net is not the tanh one.
    let spec = rl_zoo_like(continuous_spec());
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 8).unwrap();
    let mut tanh_spec = spec.clone();
    tanh_spec.activation = Activation::Tanh;
    let (relu_net, tanh_net) = (
        InferenceNet::from_varmap(&spec, &varmap).unwrap(),
        InferenceNet::from_varmap(&tanh_spec, &varmap).unwrap(),
    );
    let obs = random_obs(&spec, 4, &mut ChaCha8Rng::seed_from_u64(1));
    let (mut a, mut b) = (ActOut::default(), ActOut::default());
    relu_net.act_step(&obs, &mut a).unwrap();
    tanh_net.act_step(&obs, &mut b).unwrap();
    assert!(a.values.iter().zip(&b.values).any(|(x, y)| (x - y).abs() > 1e-3));
}

#[test]
fn heads_read_their_own_trunk_widths() {
    let spec = rl_zoo_like(continuous_spec());
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 0).unwrap();
    let shape = |name: &str| param(&varmap, name).dims().to_vec();
    assert_eq!(shape("policy.trunk.1.weight"), vec![40, 48]);
    assert_eq!(shape("policy.head.weight"), vec![3 * 2, 40]);
    assert_eq!(shape("value.trunk.0.weight"), vec![24, 4]);
    assert_eq!(shape("value.head.weight"), vec![3, 24]);
    assert_eq!(shape("transition.trunk.2.weight"), vec![20, 12]);
    // Mixer input x = [transition trunk (20), action (2)]; m = [x, h] with h of width 128.
    assert_eq!(shape("transition.mixer.0.weight"), vec![128, 22]);
    assert_eq!(shape("transition.logits.weight"), vec![9, 22 + 128]);
}

/// Without orthogonal init every linear layer is PyTorch's `nn.Linear` default: weights and
/// biases i.i.d. U(−b, b), b = 1/√fan_in. Checked on the pooled standardised values x/b of all
/// layers against the moments of U(−1, 1): mean 0, E[x²] = 1/3, E[x⁴] = 1/5 (a Gaussian of the
/// same variance would give E[x⁴] = 1/3).
#[test]
fn default_init_is_torch_uniform_with_bounds_and_moments() {
    let mut spec = rl_zoo_like(continuous_spec());
    spec.pi_hidden = vec![256, 256];
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 3).unwrap();
    let data = varmap.data().lock().unwrap();
    let mut pooled = Vec::new();
    let mut linear_layers = 0;
    for (name, var) in data.iter().filter(|(k, _)| k.ends_with(".weight")) {
        let fan_in = var.dims()[1];
        let bound = 1.0 / (fan_in as f64).sqrt();
        let bias = &data[&name.replace(".weight", ".bias")];
        let mut layer_max = 0.0f64;
        for v in flat(var.as_tensor()).into_iter().chain(flat(bias.as_tensor())) {
            let x = f64::from(v) / bound;
            assert!(x.abs() < 1.0 + 1e-6, "{name}: {v} outside ±{bound}");
            layer_max = layer_max.max(x.abs());
            pooled.push(x);
        }
        if var.elem_count() >= 1000 {
            assert!(layer_max > 0.99, "{name}: values do not reach the bound ({layer_max})");
        }
        linear_layers += 1;
    }
    assert_eq!(
        linear_layers,
        2 + 1 + 1 + 1 + 3 + 2 + 2,
        "trunks, heads, mixer, logits, gate"
    );
    let n = pooled.len() as f64;
    let moment = |k: i32| pooled.iter().map(|x| x.powi(k)).sum::<f64>() / n;
    // Standard errors of the three sample moments of U(−1, 1): √(1/3n), √(4/45n), √(1/9 − 1/25)/√n.
    assert!(moment(1).abs() < 5.0 * (1.0 / (3.0 * n)).sqrt(), "mean {}", moment(1));
    assert!(
        (moment(2) - 1.0 / 3.0).abs() < 5.0 * (4.0 / (45.0 * n)).sqrt(),
        "E[x²] {}",
        moment(2)
    );
    assert!(
        (moment(4) - 0.2).abs() < 5.0 * (1.0 / 9.0 - 1.0 / 25.0f64).sqrt() / n.sqrt(),
        "E[x⁴] {}",
        moment(4)
    );
    // The unscaled variance of the big trunk layer is ≈ 1/(3·fan_in) with fan_in = 256.
    let w = flat(data["policy.trunk.1.weight"].as_tensor());
    let var = w.iter().map(|&x| f64::from(x).powi(2)).sum::<f64>() / w.len() as f64;
    assert!((var * 3.0 * 256.0 - 1.0).abs() < 0.03, "variance {var}");
    // Per-parameter streams: a weight and its bias, or two layers, are not copies of each other.
    let b = flat(data["policy.trunk.1.bias"].as_tensor());
    assert_ne!(&w[..256], &b[..]);
    drop(data);
    // The log σ parameter is not a linear layer and starts at 0 (the learner sets log_std_init).
    assert!(flat(&param(&varmap, "log_std")).iter().all(|&v| v == 0.0));
}

#[test]
fn inference_net_rejects_bad_inputs() {
    let spec = corridor_spec();
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 0).unwrap();
    let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();
    let mut psi = vec![0.0; 16];
    assert!(net.transition_step(&[1.0], &[0.0, 1.0], &mut psi).is_err());
    assert!(net.transition_step(&[1.0], &[0.0], &mut psi[..3]).is_err());
    let mut wrong = spec.clone();
    wrong.vf_hidden = vec![32, 32];
    assert!(InferenceNet::from_varmap(&wrong, &varmap).is_err());
    let mut wrong = spec.clone();
    wrong.transition_hidden = vec![32];
    assert!(InferenceNet::from_varmap(&wrong, &varmap).is_err());
    assert!(InferenceNet::from_varmap(&spec, &VarMap::new()).is_err());
}

/// `options.switch_bias` b_g is the gate's logit offset in both forwards: with the gate and
/// logit layers zeroed, g = σ(b_g) and the softmax is uniform, so π_ψ[z,z] equals
/// (1 − 1e−8)·[(1 − σ(b_g)) + σ(b_g)/n] + 1e−8/n in candle and in the mirror; with random weights
/// the mirror still matches candle.
#[test]
fn switch_bias_is_the_gate_offset_in_candle_and_the_mirror() {
    let mut spec = corridor_spec();
    spec.switch_bias = -4.0;
    check_inference_mirror(&spec, 5);
    let varmap = VarMap::new();
    let model = OptionPolicy::new(&spec, &varmap, 1).unwrap();
    for name in [
        "transition.gate.weight",
        "transition.gate.bias",
        "transition.logits.weight",
        "transition.logits.bias",
    ] {
        let var = varmap.data().lock().unwrap()[name].clone();
        var.set(&var.zeros_like().unwrap()).unwrap();
    }
    let n = spec.n_options;
    let g = 1.0 / (1.0 + 4f64.exp());
    let want_diag = (1.0 - 1e-8) * ((1.0 - g) + g / n as f64) + 1e-8 / n as f64;
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let (obs, actions) = (random_obs(&spec, 3, &mut rng), random_actions(&spec, 3, &mut rng));
    let feats = model
        .features(&Tensor::from_vec(obs.clone(), (3, spec.raw_obs_dim()), &Device::Cpu).unwrap())
        .unwrap();
    let candle_psi = flat(&model.transition(&feats, &action_tensor(&spec, &actions)).unwrap());
    let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();
    let mut mirror_psi = vec![0.0f32; 3 * n * n];
    net.transition_step(&obs, &actions, &mut mirror_psi).unwrap();
    for psi in [&candle_psi, &mirror_psi] {
        for (i, p) in psi.iter().enumerate() {
            let (z, zp) = ((i / n) % n, i % n);
            let want = if z == zp {
                want_diag
            } else {
                (1.0 - want_diag) / (n - 1) as f64
            };
            assert!((*p as f64 - want).abs() < 1e-6, "psi[{z},{zp}] = {p}, want {want}");
        }
    }
}
