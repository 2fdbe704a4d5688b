//! docs/comparison-algorithms.md, "Recurrent acting and state0": the plain-f32 acting mirror of a `ppo-lstm` network
//! steps exactly what
//! the candle model computes on the same sequence: with the critic's own LSTM
//! (`enable_critic_lstm`, state `[h_pi, c_pi, h_vf, c_vf]`) and with sb3-contrib's linear critic
//! (state `[h_pi, c_pi]`), the log-probabilities, values and carried states of every step agree,
//! an episode start (the state zeroed by the caller) included.

use soap_common::candle_core::{DType, Device, Tensor};
use soap_common::candle_nn::VarMap;
use soap_common::model::{ActOut, InferenceNet, OptionPolicy, PolicySpec};
use soap_envs::Space;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const HIDDEN: usize = 5;
const OBS: usize = 3;
const STEPS: usize = 7;
/// The step whose state is zeroed first (an episode start inside the sequence).
const START: usize = 4;

#[test]
fn acting_mirror_equals_candle_with_either_critic() {
    for critic_lstm in [true, false] {
        let mut spec = PolicySpec::new(
            1,
            Space::Box {
                low: vec![-1.0; OBS],
                high: vec![1.0; OBS],
            },
            Space::Discrete(4),
        );
        spec.with_transition = false;
        spec.pi_hidden = vec![6];
        spec.vf_hidden = vec![];
        spec.lstm_hidden_size = HIDDEN;
        spec.critic_lstm = critic_lstm;
        let varmap = VarMap::new();
        let model = OptionPolicy::new(&spec, &varmap, 9).unwrap();
        let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();
        let d = spec.state_dim();
        assert_eq!(d, if critic_lstm { 4 } else { 2 } * HIDDEN);

        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let obs: Vec<f32> = (0..STEPS * OBS).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
        let state0: Vec<f32> = (0..d).map(|_| rng.random::<f32>() - 0.5).collect();

        // The mirror, one step at a time; the caller zeroes the state at the episode start.
        let (mut state, mut out) = (state0.clone(), ActOut::default());
        let (mut log_pi, mut values) = (Vec::new(), Vec::new());
        for t in 0..STEPS {
            if t == START {
                state.fill(0.0);
            }
            net.act_recurrent(&obs[t * OBS..(t + 1) * OBS], &mut state, &mut out)
                .unwrap();
            log_pi.extend_from_slice(&out.dist);
            values.push(out.values[0]);
        }

        // candle: one sequence from state0 with the same reset.
        let dev = Device::Cpu;
        let feats = model
            .features(&Tensor::from_vec(obs.clone(), (STEPS, OBS), &dev).unwrap())
            .unwrap();
        let starts: Vec<f32> = (0..STEPS).map(|t| f32::from(u8::from(t == START))).collect();
        let lstm = model.lstm().expect("a recurrent model");
        let (pi, vf) = lstm
            .latents(
                &feats,
                &Tensor::from_vec(starts, (1, STEPS), &dev).unwrap(),
                &Tensor::from_vec(state0, (1, d), &dev).unwrap(),
            )
            .unwrap();
        let want_log_pi: Vec<f32> = candle_log_softmax(&model.action_dist(&pi).unwrap());
        let want_values: Vec<f32> = model.values(&vf).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        let close = |a: &[f32], b: &[f32], what: &str| {
            assert_eq!(a.len(), b.len(), "{what}");
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                assert!(
                    (x - y).abs() <= 1e-5,
                    "critic_lstm {critic_lstm}: {what}[{i}] mirror {x} vs candle {y}"
                );
            }
        };
        close(&log_pi, &want_log_pi, "log π");
        close(&values, &want_values, "V");
        // The actor's h after the last step is the last policy latent in both (and the critic's
        // the last value latent, when it has an LSTM).
        close(&state[..HIDDEN], &last_row(&pi), "h_pi");
        if critic_lstm {
            close(&state[2 * HIDDEN..3 * HIDDEN], &last_row(&vf), "h_vf");
        }
        assert_eq!(model.dtype(), DType::F32);
    }
}

/// The last row of a T × H tensor.
fn last_row(t: &Tensor) -> Vec<f32> {
    t.narrow(0, STEPS - 1, 1)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}

/// Log-probabilities of the action logits (T × 1 × A or T × A), flattened.
fn candle_log_softmax(logits: &Tensor) -> Vec<f32> {
    let flat = logits.flatten_from(1).unwrap();
    soap_common::candle_nn::ops::log_softmax(&flat, 1)
        .unwrap()
        .flatten_all()
        .unwrap()
        .to_vec1()
        .unwrap()
}
