//! Training smoke tests at the paper's smallest budget: SOAP and PPO-LSTM must solve corridor-l3
//! in 8k steps, DAC (and PPOC) reach the paper's level there.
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

/// Mean `final_return_mean` of `algo` on corridor-l3 at the paper's 8k budget over seeds 1..=3,
/// with the per-seed values (docs/comparison-algorithms.md, "Option-critic settings").
fn corridor_l3_mean(algo: &str) -> (f64, Vec<f64>) {
    let returns: Vec<f64> = (1..=3u64)
        .map(|seed| {
            let dir = scratch_dir(&format!("smoke-l3-{algo}-s{seed}"));
            let seed_arg = seed.to_string();
            train(
                &dir,
                &[
                    "--env",
                    "corridor-l3",
                    "--algo",
                    algo,
                    "--total-steps",
                    "8000",
                    "--seed",
                    &seed_arg,
                ],
            );
            let s = summary(&dir);
            assert!(s["env_steps"].as_u64().unwrap() >= 8000);
            assert_eq!(s["learner_backend"], "candle", "{algo} trains on the candle path");
            s["final_return_mean"].as_f64().expect("episodes finished")
        })
        .collect();
    (returns.iter().sum::<f64>() / returns.len() as f64, returns)
}

/// DAC on corridor-l3 in 8k steps: mean ≥ 0.8 over 3 seeds (the paper: 0.90 over 5).
#[test]
fn dac_corridor_l3_three_seeds() {
    let (mean, per_seed) = corridor_l3_mean("dac");
    assert!(mean >= 0.8, "DAC corridor-l3 mean {mean} < 0.8 (per seed {per_seed:?})");
}

/// PPOC (the authors' final form, `--algo ppoc`'s default) on corridor-l3 in 8k steps: mean
/// ≥ 0.6 over seeds 1–3 (the paper: 0.76 over 5; the authors' code here: 0.78 over seeds 1–10).
/// Measured: 0.72, 0.82, 0.82 on seeds 1–3 (docs/results/baselines.md).
#[test]
fn ppoc_corridor_l3_three_seeds() {
    let (mean, per_seed) = corridor_l3_mean("ppoc");
    assert!(
        mean >= 0.6,
        "PPOC corridor-l3 mean {mean} < 0.6 (per seed {per_seed:?})"
    );
}

/// PPO-LSTM (sb3-contrib RecurrentPPO with the paper's corridor settings, docs/comparison-algorithms.md, "PPO-LSTM")
/// on corridor-l3 in the paper's 8k steps, seeds 1–3: the mean of the final returns must reach
/// 0.9 (the paper reports 0.99).
#[test]
fn ppo_lstm_corridor_l3_three_seeds() {
    let (mean, per_seed) = corridor_l3_mean("ppo-lstm");
    assert!(
        mean >= 0.9,
        "PPO-LSTM corridor-l3 mean {mean} < 0.9 (per seed {per_seed:?})"
    );
}
