//! The fast learner path (`soap_common::fast`, ARCHITECTURE.md, "The fast learner") against the candle path,
//! which is the reference: on the same minibatches and parameters, the losses, the logged
//! scalars and every parameter's gradient agree for SOAP, PPOEM and PPO, discrete and
//! continuous, on one thread and several, and a few clipped Adam steps land on the same
//! parameters.
//!
//! The norm: per parameter tensor, `‖g_fast − g_candle‖₂ ≤ 1e-5 · ‖g_candle‖₂` (relative L2),
//! and `|x_fast − x_candle| ≤ 1e-5 · max(|x_candle|, 1)` for the scalars.

use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use soap_common::algo::{ppo::ppo_loss, ppoem::ppoem_loss, soap::soap_loss};
use soap_common::candle_core::{DType, Device, Tensor};
use soap_common::candle_nn::VarMap;
use soap_common::config::Algo;
use soap_common::fast::synthetic::behaviour_minibatch;
use soap_common::fast::{FastTrainer, FlatBatch};
use soap_common::loss::{LossCoefs, LossOutput, Minibatch};
use soap_common::model::{Features, OptionPolicy, PolicySpec};
use soap_common::optim::{clip_grad_norm, sorted_vars, Adam, AdamConfig, FlatParams, NormSum};
use soap_envs::Space;

const TOL: f64 = 1e-5;
/// The L2 difference under which a gradient tensor agrees whatever its norm: one that is nearly
/// zero (a saturated switch gate on a CnnPolicy, ‖g‖ ~ 1e-4 where the others are 1–100) has no
/// meaningful relative error in f32.
const ABS_FLOOR: f64 = 1e-7;
const B: usize = 64;
const MAX_NORM: f64 = 0.3;

fn boxed(d: usize) -> Space {
    Space::Box {
        low: vec![-1.0; d],
        high: vec![1.0; d],
    }
}

fn randn(rng: &mut ChaCha8Rng, len: usize, scale: f32) -> Vec<f32> {
    (0..len).map(|_| scale * rng.sample::<f32, _>(StandardNormal)).collect()
}

/// Adds N(0, scale²) noise to every parameter: the current policy some steps after acting.
fn perturb(varmap: &VarMap, scale: f32, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for (_, var) in sorted_vars(varmap).unwrap() {
        let noise = Tensor::from_vec(randn(&mut rng, var.elem_count(), scale), var.dims(), &Device::Cpu).unwrap();
        var.set(&var.as_tensor().add(&noise).unwrap()).unwrap();
    }
}

fn behaviour_batch(model: &OptionPolicy, algo: Algo, seed: u64) -> Minibatch {
    behaviour_minibatch(model, algo, B, seed).unwrap()
}

const COEFS: LossCoefs = LossCoefs {
    clip_coef: 0.2,
    ent_coef: 0.01,
    vf_coef: 0.5,
    norm_adv: true,
    ppoc_variant: soap_common::loss::PpocVariant::Authors,
    ppoc_baseline: soap_common::loss::PpocBaseline::State,
};

fn candle_loss(algo: Algo, model: &OptionPolicy, mb: &Minibatch) -> LossOutput {
    match algo {
        Algo::Soap => soap_loss(model, mb, &COEFS),
        Algo::Ppoem => ppoem_loss(model, mb, &COEFS),
        Algo::Ppo => ppo_loss(model, mb, &COEFS),
        Algo::Ppoc | Algo::Dac => unreachable!("the fast path does not cover {algo}"),
        Algo::PpoLstm => unreachable!("the fast path has no LSTM; ppo-lstm is not compared"),
    }
    .unwrap()
}

fn close(what: &str, got: f64, want: f64) {
    assert!(
        (got - want).abs() <= TOL * want.abs().max(1.0),
        "{what}: fast {got} vs candle {want}"
    );
}

fn l2(a: &[f32]) -> f64 {
    a.iter().map(|y| f64::from(*y).powi(2)).sum::<f64>().sqrt()
}

fn rel_l2(a: &[f32], b: &[f32]) -> f64 {
    let diff: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum();
    let norm: f64 = b.iter().map(|y| f64::from(*y).powi(2)).sum();
    diff.sqrt() / norm.sqrt().max(f64::MIN_POSITIVE)
}

struct Case {
    algo: Algo,
    obs: Space,
    act: Space,
    threads: usize,
    spec_edit: fn(&mut PolicySpec),
}

fn spec_of(case: &Case) -> PolicySpec {
    let n = if case.algo == Algo::Ppo { 1 } else { 4 };
    let mut spec = PolicySpec::new(n, case.obs.clone(), case.act.clone());
    spec.with_transition = case.algo != Algo::Ppo;
    (case.spec_edit)(&mut spec);
    spec
}

/// Loss, scalars and every gradient of one case, fast vs candle.
fn check_case(case: &Case, seed: u64) {
    let spec = spec_of(case);
    let varmap = VarMap::new();
    let model = OptionPolicy::new(&spec, &varmap, seed).unwrap();
    perturb(&varmap, 0.1, seed + 1);
    let mb = behaviour_batch(&model, case.algo, seed + 2);
    // Enough change that some samples leave the clip band and some stay in it (PPO's single
    // ratio moves more than SOAP's option mixture for the same noise).
    // A NatureCNN's features move far more for the same noise on every one of its weights.
    let noise = match (spec.features, case.algo) {
        (Features::NatureCnn { .. }, Algo::Ppo) => 0.01,
        (Features::NatureCnn { .. }, _) => 0.02,
        (Features::Flatten, Algo::Ppo) => 0.07,
        (Features::Flatten, _) => 0.3,
    };
    perturb(&varmap, noise, seed + 3);

    let out = candle_loss(case.algo, &model, &mb);
    let grads = out.loss.backward().unwrap();
    let params = FlatParams::new(&varmap).unwrap();
    let mut fast = FastTrainer::new(&spec, &params, case.threads).unwrap();
    let got = fast
        .loss_and_grad(
            &params.values,
            case.algo,
            &FlatBatch::from_minibatch(&mb).unwrap(),
            &COEFS,
        )
        .unwrap();
    let obs = match (&case.obs, spec.features) {
        (_, Features::NatureCnn { shape }) => format!("image {shape:?}"),
        (obs, Features::Flatten) => format!("{obs:?}"),
    };
    let label = format!("{:?} {obs}/{:?} threads {}", case.algo, case.act, case.threads);
    close(
        &format!("{label} loss"),
        f64::from(got.loss),
        f64::from(out.loss.to_scalar::<f32>().unwrap()),
    );
    for (what, g, w) in [
        ("policy_loss", got.stats.policy_loss, out.stats.policy_loss),
        ("value_loss", got.stats.value_loss, out.stats.value_loss),
        ("entropy", got.stats.entropy, out.stats.entropy),
        ("approx_kl", got.stats.approx_kl, out.stats.approx_kl),
        ("clipfrac", got.stats.clipfrac, out.stats.clipfrac),
    ] {
        close(&format!("{label} {what}"), f64::from(g), f64::from(w));
    }
    assert!(
        out.stats.clipfrac > 0.0 && out.stats.clipfrac < 1.0,
        "{label}: both clip branches are exercised (clipfrac {})",
        out.stats.clipfrac
    );

    let active: Vec<_> = fast.active().to_vec();
    let by_range: BTreeMap<usize, &std::ops::Range<usize>> = active.iter().map(|r| (r.start, r)).collect();
    let mut compared = 0;
    for (name, range) in params.entries() {
        let var = sorted_vars(&varmap)
            .unwrap()
            .into_iter()
            .find(|(n, _)| n == name)
            .unwrap()
            .1;
        match grads.get(var.as_tensor()) {
            Some(g) => {
                assert!(
                    by_range.contains_key(&range.start),
                    "{label}: {name} has a candle gradient"
                );
                let want: Vec<f32> = g
                    .to_dtype(DType::F32)
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1()
                    .unwrap();
                let got = &fast.grads()[range.clone()];
                let err = rel_l2(got, &want);
                let abs = err * l2(&want);
                assert!(
                    err <= TOL || abs <= ABS_FLOOR,
                    "{label}: gradient of {name} differs by {err:e} (relative L2)"
                );
                compared += 1;
            }
            None => assert!(
                !by_range.contains_key(&range.start),
                "{label}: {name} has no candle gradient"
            ),
        }
    }
    assert_eq!(compared, active.len());
}

fn same(_: &mut PolicySpec) {}

#[test]
fn losses_and_gradients_equal_the_candle_path() {
    let corridor = (Space::Discrete(5), Space::Discrete(2));
    let cont = (boxed(3), boxed(2));
    let mut seed = 10;
    for algo in [Algo::Soap, Algo::Ppoem, Algo::Ppo] {
        for (obs, act) in [corridor.clone(), cont.clone(), (boxed(4), Space::Discrete(3))] {
            for threads in [1, 2] {
                seed += 10;
                check_case(
                    &Case {
                        algo,
                        obs: obs.clone(),
                        act: act.clone(),
                        threads,
                        spec_edit: same,
                    },
                    seed,
                );
            }
        }
    }
}

/// Other shapes: one wide policy layer with narrower value and transition trunks and a
/// three-layer mixer (tanh) with a non-default switch bias; deep ReLU trunks of unequal depths with PyTorch's default init
/// (rl-zoo's MuJoCo form, `model.activation = relu`, `ortho_init = false`); uneven slices
/// over three threads.
#[test]
fn other_network_shapes_and_thread_counts_agree() {
    fn shallow(s: &mut PolicySpec) {
        s.pi_hidden = vec![96];
        s.vf_hidden = vec![40];
        s.transition_hidden = vec![24];
        s.transition_depth = 3;
        s.transition_width = 40;
        s.switch_bias = -3.0;
    }
    fn deep(s: &mut PolicySpec) {
        s.pi_hidden = vec![32, 48, 16];
        s.vf_hidden = vec![16, 8];
        s.transition_hidden = vec![32, 48, 16];
        s.activation = soap_common::model::activation::Activation::Relu;
        s.ortho_init = false;
        s.transition_depth = 1;
    }
    for (i, edit) in [shallow as fn(&mut PolicySpec), deep].into_iter().enumerate() {
        for algo in [Algo::Soap, Algo::Ppoem] {
            check_case(
                &Case {
                    algo,
                    obs: boxed(5),
                    act: boxed(3),
                    threads: 3,
                    spec_edit: edit,
                },
                100 + i as u64 * 7,
            );
        }
    }
}

/// A small image (2 × 36 × 36, the least NatureCNN's three convolutions take) with raw pixel
/// values 0..=255.
const IMAGE: [usize; 3] = [2, 36, 36];

fn image_space() -> Space {
    let len = IMAGE.iter().product();
    Space::Box {
        low: vec![0.0; len],
        high: vec![255.0; len],
    }
}

/// CnnPolicy as rl-zoo's Atari entry has it: NatureCNN features, no hidden layers after them.
fn cnn_policy(s: &mut PolicySpec) {
    s.features = Features::NatureCnn { shape: IMAGE };
    s.pi_hidden = vec![];
    s.vf_hidden = vec![];
    s.transition_hidden = vec![];
}

/// NatureCNN features under hidden layers (the gradient of the features sums over three trunks).
fn cnn_with_trunks(s: &mut PolicySpec) {
    s.features = Features::NatureCnn { shape: IMAGE };
    s.pi_hidden = vec![32];
    s.vf_hidden = vec![16, 8];
    s.transition_hidden = vec![24];
}

/// The NatureCNN of the fast path (im2col + GEMM per sample, /255 folded into the first
/// convolution) against candle's: losses, scalars and every gradient, the convolutions' included.
#[test]
fn nature_cnn_losses_and_gradients_equal_the_candle_path() {
    let mut seed = 300;
    for algo in [Algo::Soap, Algo::Ppoem, Algo::Ppo] {
        for (edit, threads) in [
            (cnn_policy as fn(&mut PolicySpec), 1),
            (cnn_policy, 2),
            (cnn_with_trunks, 3),
        ] {
            seed += 10;
            check_case(
                &Case {
                    algo,
                    obs: image_space(),
                    act: Space::Discrete(4),
                    threads,
                    spec_edit: edit,
                },
                seed,
            );
        }
    }
}

/// Five clipped Adam steps of SOAP on a CnnPolicy: both paths land on the same parameters.
#[test]
fn clipped_adam_steps_on_a_nature_cnn_track_the_candle_path() {
    let mut spec = PolicySpec::new(4, image_space(), Space::Discrete(4));
    cnn_policy(&mut spec);
    clipped_adam_steps_agree(&spec, 1.0);
}

/// Five clipped Adam steps (max_grad_norm 0.3) on the same minibatches: the parameters of both
/// paths stay together, and the fast path repeats itself bit for bit; also with π_ψ's rate
/// scaled (`options.transition_lr_scale`), which must move π_ψ further and nothing else.
#[test]
fn clipped_adam_steps_track_the_candle_path_and_are_deterministic() {
    let spec = PolicySpec::new(4, Space::Discrete(5), Space::Discrete(2));
    let plain = clipped_adam_steps_agree(&spec, 1.0);
    let scaled = clipped_adam_steps_agree(&spec, 3.0);
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 3).unwrap();
    let flat = FlatParams::new(&varmap).unwrap();
    let norm = |d: &[f32], r: std::ops::Range<usize>| d[r].iter().map(|x| f64::from(*x).powi(2)).sum::<f64>().sqrt();
    let (mut moved, mut others) = (0, 0);
    for (name, r) in flat.entries() {
        let (a, b) = (norm(&plain, r.clone()), norm(&scaled, r));
        if name.starts_with("transition.") {
            // Three times the rate is not three times the distance over five steps (Adam's steps
            // change sign as the gradient does, and clipping couples the groups): 1.6-2.7 here.
            assert!(b > 1.4 * a, "{name}: {b} against {a}");
            moved += 1;
        } else {
            assert!((0.9 * a..1.1 * a).contains(&b), "{name}: {b} against {a}");
            others += 1;
        }
    }
    assert!(moved > 0 && others > 0);
}

/// The parameter change of five clipped steps with π_ψ's learning rate times `scale`, after
/// checking that the fast path gives the candle path's change on `spec`'s network.
fn clipped_adam_steps_agree(spec: &PolicySpec, scale: f64) -> Vec<f32> {
    let adam_for = |params: &FlatParams| {
        let mut adam = Adam::new(params, AdamConfig::default());
        assert!(adam.scale_lr("transition.", scale) > 0);
        adam
    };
    let run_fast = |threads: usize| {
        let varmap = VarMap::new();
        let model = OptionPolicy::new(spec, &varmap, 3).unwrap();
        let batches: Vec<_> = (0..5).map(|k| behaviour_batch(&model, Algo::Soap, 40 + k)).collect();
        let mut params = FlatParams::new(&varmap).unwrap();
        let mut adam = adam_for(&params);
        let mut fast = FastTrainer::new(spec, &params, threads).unwrap();
        let mut norms = Vec::new();
        for mb in &batches {
            fast.loss_and_grad(
                &params.values,
                Algo::Soap,
                &FlatBatch::from_minibatch(mb).unwrap(),
                &COEFS,
            )
            .unwrap();
            norms.push(fast.clip(MAX_NORM));
            adam.step(&mut params.values, fast.grads(), fast.active());
        }
        (params.values, norms, adam.state())
    };
    let varmap = VarMap::new();
    let model = OptionPolicy::new(spec, &varmap, 3).unwrap();
    let mut params = FlatParams::new(&varmap).unwrap();
    let init = params.values.clone();
    let batches: Vec<_> = (0..5).map(|k| behaviour_batch(&model, Algo::Soap, 40 + k)).collect();
    let mut adam = adam_for(&params);
    let mut norms = Vec::new();
    let (mut grads, mut active) = (Vec::new(), Vec::new());
    for mb in &batches {
        let store = soap_loss(&model, mb, &COEFS).unwrap().loss.backward().unwrap();
        params.gather_grads(&store, &mut grads, &mut active).unwrap();
        norms.push(clip_grad_norm(&mut grads, &active, MAX_NORM, NormSum::Sequential));
        adam.step(&mut params.values, &grads, &active);
        params.push().unwrap();
    }
    let want = FlatParams::new(&varmap).unwrap().values;
    assert_eq!(want, params.values, "the candle variables are the buffer's view");
    let (got, fast_norms, state) = run_fast(2);
    assert_eq!(state.step, 5);
    for (g, w) in fast_norms.iter().zip(&norms) {
        close("gradient norm", *g, *w);
    }
    assert!(norms.iter().any(|x| *x > MAX_NORM), "clipping is exercised: {norms:?}");
    // Adam divides by √v, so the step of a near-zero gradient entry is sensitive to its last
    // bits: the change of the parameters is compared as a whole.
    let delta = |p: &[f32]| -> Vec<f32> { p.iter().zip(&init).map(|(a, b)| a - b).collect() };
    let err = rel_l2(&delta(&got), &delta(&want));
    assert!(err <= 1e-3, "parameter change differs by {err:e} (relative L2)");
    assert_eq!(run_fast(2), (got.clone(), fast_norms, state), "same threads, same bits");
    let one_thread = run_fast(1).0;
    assert!(rel_l2(&delta(&one_thread), &delta(&want)) <= 1e-3);
    delta(&want)
}
