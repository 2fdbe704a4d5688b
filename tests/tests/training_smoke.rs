//! Training smoke tests at the paper's smallest budget: SOAP and PPO-LSTM must solve corridor-l3
//! in 8k steps.
use soap_tests::{corridor_l3_soap, scratch_dir, summary, train};

fn soap_solves_corridor_l3(seed: u64) {
    let dir = scratch_dir(&format!("smoke-l3-s{seed}"));
    let seed_arg = seed.to_string();
    train(&dir, &corridor_l3_soap(&["--total-steps", "8000", "--seed", &seed_arg]));
    let s = summary(&dir);
    let ret = s["final_return_mean"].as_f64().expect("episodes finished");
    assert!(s["env_steps"].as_u64().unwrap() >= 8000);
    assert!(ret >= 0.9, "seed {seed}: final_return_mean {ret} < 0.9");
    let progress = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
    assert_eq!(progress.lines().count(), 1 + 125, "header + one row per update");
    assert!(dir.join("checkpoint/model.safetensors").exists());
}

#[test]
fn soap_corridor_l3_seed1() {
    soap_solves_corridor_l3(1);
}

#[test]
fn soap_corridor_l3_seed2() {
    soap_solves_corridor_l3(2);
}

#[test]
fn soap_corridor_l3_seed3() {
    soap_solves_corridor_l3(3);
}

/// PPO-LSTM (sb3-contrib RecurrentPPO with the paper's corridor settings, ARCHITECTURE.md §12)
/// on corridor-l3 in the paper's 8k steps, seeds 1–3: the mean of the final returns must reach
/// 0.9 (the paper reports 0.99). One test so the three runs share the threshold on their mean.
#[test]
fn ppo_lstm_corridor_l3_three_seeds() {
    let mut returns = Vec::new();
    for seed in 1..=3u64 {
        let dir = scratch_dir(&format!("smoke-lstm-l3-s{seed}"));
        let seed_arg = seed.to_string();
        train(
            &dir,
            &[
                "--env",
                "corridor-l3",
                "--algo",
                "ppo-lstm",
                "--total-steps",
                "8000",
                "--seed",
                &seed_arg,
            ],
        );
        let s = summary(&dir);
        assert_eq!(s["learner_backend"], "candle", "the LSTM trains on candle");
        assert!(s["env_steps"].as_u64().unwrap() >= 8000);
        returns.push(s["final_return_mean"].as_f64().expect("episodes finished"));
    }
    let mean = returns.iter().sum::<f64>() / returns.len() as f64;
    assert!(
        mean >= 0.9,
        "PPO-LSTM corridor-l3 final returns {returns:?}, mean {mean} < 0.9"
    );
}
