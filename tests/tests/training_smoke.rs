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
    phases_add_up(&s);
}

/// summary.json's `time`: every phase measured, in-process acting split into its env and policy
/// parts, and the phases together within the run's wall time (start-up is in none of them).
fn phases_add_up(s: &serde_json::Value) {
    let t = |k: &str| s["time"][k].as_f64().unwrap_or_else(|| panic!("summary.json time.{k}"));
    let wall = s["wall_s"].as_f64().unwrap();
    let top = [
        "acting_s",
        "targets_s",
        "gather_s",
        "forward_s",
        "backward_s",
        "reduce_s",
        "optimizer_s",
        "publish_s",
        "logging_s",
    ];
    for k in [
        "acting_s",
        "env_s",
        "policy_s",
        "targets_s",
        "gather_s",
        "forward_s",
        "backward_s",
        "optimizer_s",
    ] {
        assert!(t(k) > 0.0, "time.{k} = {}", t(k));
    }
    assert!(t("env_s") + t("policy_s") <= t("acting_s"), "acting's parts exceed it");
    let sum: f64 = top.iter().map(|k| t(k)).sum();
    assert!(
        sum <= wall && sum > 0.3 * wall,
        "phases sum to {sum} s of a {wall} s run"
    );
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
