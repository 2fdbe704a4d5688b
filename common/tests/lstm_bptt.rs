//! docs/comparison-algorithms.md, "Training through time"; docs/testing.md: `ppo-lstm`'s sequence loss back-propagates
//! through time
//! correctly, and the LSTM state resets at an episode start inside a sequence.
//!
//! A small recurrent policy in f64 (tanh trunks so the loss is smooth, a clip range wide enough
//! that no ratio reaches it). The minibatch holds two padded sequences; the first has an episode
//! start at its fourth step. The independent reference is the same steps laid out as three
//! sequences, the episode start beginning a sequence of its own from the zero state, whose loss
//! needs no reset inside a sequence: central finite differences of that reference must equal
//! candle's gradient of the joined layout for every parameter. Without the reset the joined
//! layout carries the first episode's state into the second and its gradient differs, so the
//! check fails if the reset is removed. Both critics are checked: an LSTM of its own
//! (`enable_critic_lstm`, state 4H) and sb3-contrib's linear critic (state 2H).

use soap_common::algo::ppo_lstm::{recurrent_ppo_loss, SequenceBatch};
use soap_common::candle_core::{DType, Device, Tensor, Var};
use soap_common::candle_nn::VarMap;
use soap_common::loss::{LossCoefs, Minibatch};
use soap_common::model::{Activation, OptionPolicy, PolicySpec};
use soap_envs::Space;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const HIDDEN: usize = 3;
const OBS: usize = 2;
/// Real steps: 5 in the first sequence (episode start at its index 3), 3 in the second.
const N: usize = 8;

fn policy(critic_lstm: bool) -> (OptionPolicy, VarMap) {
    let mut spec = PolicySpec::new(
        1,
        Space::Box {
            low: vec![-1.0; OBS],
            high: vec![1.0; OBS],
        },
        Space::Discrete(3),
    );
    spec.pi_hidden = vec![4];
    spec.vf_hidden = vec![3];
    spec.activation = Activation::Tanh;
    spec.ortho_init = false;
    spec.with_transition = false;
    spec.lstm_hidden_size = HIDDEN;
    spec.critic_lstm = critic_lstm;
    let varmap = VarMap::new();
    let model = OptionPolicy::new_with_dtype(&spec, &varmap, 3, DType::F64).unwrap();
    (model, varmap)
}

fn t(v: Vec<f64>, shape: &[usize]) -> Tensor {
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

/// The per-step data of the N real steps and the two layouts of them.
struct Case {
    /// Recurrent state per sequence (4H or 2H).
    d: usize,
    obs: Vec<Vec<f64>>,
    state0: [Vec<f64>; 2],
    steps: Minibatch,
}

fn case(d: usize) -> Case {
    let mut rng = ChaCha8Rng::seed_from_u64(17);
    let mut randn = |n: usize, s: f64| -> Vec<f64> { (0..n).map(|_| s * (rng.random::<f64>() * 2.0 - 1.0)).collect() };
    let obs: Vec<Vec<f64>> = (0..N).map(|_| randn(OBS, 1.0)).collect();
    let state0 = [randn(d, 0.8), randn(d, 0.8)];
    let steps = Minibatch {
        obs: t(obs.concat(), &[N, OBS]),
        actions: Tensor::from_vec(vec![0u32, 2, 1, 1, 0, 2, 2, 1], N, &Device::Cpu).unwrap(),
        zeta: t(vec![1.0; N], &[N, 1]),
        alpha: t(vec![1.0; N], &[N]),
        // log π_old near log(1/3), so every ratio is near 1, far inside the clip range.
        log_pi_old: t(randn(N, 0.2).into_iter().map(|x| x - 3f64.ln()).collect(), &[N, 1]),
        psi_old: t(vec![1.0; N], &[N, 1, 1]),
        returns: t(randn(N, 1.0), &[N, 1]),
        values_old: t(vec![0.0; N], &[N, 1]),
        adv: t(randn(N, 1.5).into_iter().map(|a| a + 0.3).collect(), &[N, 1]),
        joint: None,
        prev_option: None,
    };
    Case { d, obs, state0, steps }
}

/// Sequences given as (first real step, length, start state, episode_start flags) padded to L.
fn layout(c: &Case, seqs: &[(usize, usize, Vec<f64>, Vec<f64>)]) -> SequenceBatch {
    let l = seqs.iter().map(|s| s.1).max().unwrap();
    let mut obs = vec![0.0; seqs.len() * l * OBS];
    let mut starts = vec![0.0; seqs.len() * l];
    let (mut state0, mut valid) = (Vec::new(), Vec::new());
    for (q, (first, len, s0, flags)) in seqs.iter().enumerate() {
        state0.extend_from_slice(s0);
        for (j, &flag) in flags.iter().enumerate().take(*len) {
            let row = q * l + j;
            obs[row * OBS..(row + 1) * OBS].copy_from_slice(&c.obs[first + j]);
            starts[row] = flag;
            valid.push(row as u32);
        }
    }
    SequenceBatch {
        obs: t(obs, &[seqs.len() * l, OBS]),
        episode_start: t(starts, &[seqs.len(), l]),
        state0: t(state0, &[seqs.len(), c.d]),
        valid: Tensor::from_vec(valid, N, &Device::Cpu).unwrap(),
        steps: c.steps.clone(),
    }
}

/// The two sequences, the first with an episode start at index 3 (`reset`) or without one.
fn joined(c: &Case, reset: bool) -> SequenceBatch {
    let flag = if reset { 1.0 } else { 0.0 };
    layout(
        c,
        &[
            (0, 5, c.state0[0].clone(), vec![0.0, 0.0, 0.0, flag, 0.0]),
            (5, 3, c.state0[1].clone(), vec![0.0; 3]),
        ],
    )
}

/// The same steps as three sequences, the second episode from the zero state: no reset inside.
fn split(c: &Case) -> SequenceBatch {
    layout(
        c,
        &[
            (0, 3, c.state0[0].clone(), vec![0.0; 3]),
            (3, 2, vec![0.0; c.d], vec![0.0; 2]),
            (5, 3, c.state0[1].clone(), vec![0.0; 3]),
        ],
    )
}

const COEFS: LossCoefs = LossCoefs {
    clip_coef: 1e3,
    ent_coef: 0.01,
    vf_coef: 0.5,
    norm_adv: true,
    ppoc_variant: soap_common::loss::PpocVariant::Authors,
    ppoc_baseline: soap_common::loss::PpocBaseline::State,
};

fn loss(model: &OptionPolicy, b: &SequenceBatch) -> f64 {
    recurrent_ppo_loss(model, b, &COEFS)
        .unwrap()
        .loss
        .to_scalar::<f64>()
        .unwrap()
}

fn vars(varmap: &VarMap) -> Vec<(String, Var)> {
    let data = varmap.data().lock().unwrap();
    let mut v: Vec<(String, Var)> = data.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

fn flat(t: &Tensor) -> Vec<f64> {
    t.flatten_all().unwrap().to_vec1::<f64>().unwrap()
}

#[test]
fn lstm_bptt_matches_finite_differences() {
    for critic_lstm in [true, false] {
        bptt_matches_finite_differences(critic_lstm);
    }
}

fn bptt_matches_finite_differences(critic_lstm: bool) {
    let (model, varmap) = policy(critic_lstm);
    assert_eq!(model.spec().state_dim(), if critic_lstm { 4 } else { 2 } * HIDDEN);
    let c = case(model.spec().state_dim());
    let (with_reset, without_reset, reference) = (joined(&c, true), joined(&c, false), split(&c));
    let l_joined = loss(&model, &with_reset);
    let l_split = loss(&model, &reference);
    assert!((l_joined - l_split).abs() < 1e-12, "{l_joined} vs {l_split}");

    let grads = recurrent_ppo_loss(&model, &with_reset, &COEFS)
        .unwrap()
        .loss
        .backward()
        .unwrap();
    let grads_no_reset = recurrent_ppo_loss(&model, &without_reset, &COEFS)
        .unwrap()
        .loss
        .backward()
        .unwrap();
    let h = 1e-6;
    let (mut checked, mut worst_no_reset) = (0usize, 0f64);
    for (name, var) in vars(&varmap) {
        let g = flat(
            grads
                .get(var.as_tensor())
                .unwrap_or_else(|| panic!("no gradient for {name}")),
        );
        let g_no = grads_no_reset.get(var.as_tensor()).map(flat);
        let base = flat(var.as_tensor());
        let shape = var.as_tensor().dims().to_vec();
        for k in 0..base.len() {
            let mut plus = base.clone();
            plus[k] += h;
            var.set(&t(plus, &shape)).unwrap();
            let lp = loss(&model, &reference);
            let mut minus = base.clone();
            minus[k] -= h;
            var.set(&t(minus, &shape)).unwrap();
            let lm = loss(&model, &reference);
            var.set(&t(base.clone(), &shape)).unwrap();
            let fd = (lp - lm) / (2.0 * h);
            assert!(
                (g[k] - fd).abs() <= 1e-6 * (1.0 + fd.abs()),
                "{name}[{k}]: BPTT {} vs finite differences {fd}",
                g[k]
            );
            if let Some(g_no) = &g_no {
                worst_no_reset = worst_no_reset.max((g_no[k] - fd).abs());
            }
            checked += 1;
        }
    }
    let total: usize = vars(&varmap).iter().map(|(_, v)| v.elem_count()).sum();
    assert!(
        checked == total && total > 100,
        "every parameter entry checked ({checked} of {total})"
    );
    let critic = if critic_lstm {
        "lstm_critic.weight_hh_l0"
    } else {
        "critic.weight"
    };
    assert!(vars(&varmap).iter().any(|(name, _)| name == critic), "{critic} exists");
    assert!(
        worst_no_reset > 1e-3,
        "without the reset the gradient must differ from the reference (max diff {worst_no_reset})"
    );
}
