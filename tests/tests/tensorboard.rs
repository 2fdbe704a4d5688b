//! The learner's TensorBoard event files, read back by TensorBoard's own Python reader
//! (`EventAccumulator`, PyPI `tensorboard` from `make py-tools`): SB3's tag names, one scalar per
//! update at step = env steps, and the values of progress.csv, for in-process and distributed
//! runs. Without the venv the test says so and skips.
use soap_tests::cluster::{start_learner, wait_finished};
use soap_tests::{progress_columns, scratch_dir, tensorboard_scalars, train};
use std::path::Path;
use std::time::Duration;

/// A short CartPole PPO run (rl-zoo settings: 8 envs, a linear learning-rate schedule).
const CARTPOLE_PPO: [&str; 8] = [
    "--env",
    "CartPole-v1",
    "--algo",
    "ppo",
    "--total-steps",
    "2048",
    "--seed",
    "1",
];

const TRAIN_TAGS: [&str; 8] = [
    "train/policy_gradient_loss",
    "train/value_loss",
    "train/entropy_loss",
    "train/approx_kl",
    "train/clip_fraction",
    "train/explained_variance",
    "train/learning_rate",
    "time/fps",
];

/// How many `events.out.tfevents.*` files `dir` holds.
fn events_files(dir: &Path) -> usize {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("events.out.tfevents."))
        .count()
}

fn assert_matches_csv(dir: &Path, what: &str) {
    let Some(scalars) = tensorboard_scalars(dir) else {
        return;
    };
    let cols = progress_columns(dir);
    let steps: Vec<i64> = cols["env_steps"].iter().map(|&s| s as i64).collect();
    assert!(steps.len() >= 2, "{what}: a few updates: {steps:?}");
    for tag in TRAIN_TAGS.iter().chain(&["rollout/ep_rew_mean", "rollout/ep_len_mean"]) {
        assert!(
            scalars.contains_key(*tag),
            "{what}: tag {tag} missing: {:?}",
            scalars.keys()
        );
    }
    // TensorBoard keeps f32 scalars: the csv's f64, rounded to f32, exactly.
    let close = |a: f64, b: f64| a == b;
    let expect = |tag: &str, values: Vec<f64>| {
        let got = &scalars[tag];
        assert_eq!(
            got.iter().map(|p| p.0).collect::<Vec<_>>(),
            steps,
            "{what}: {tag}: one scalar per update at step = env_steps"
        );
        for ((step, v), want) in got.iter().zip(values) {
            let want32 = want as f32 as f64;
            assert!(close(*v, want32), "{what}: {tag} at {step}: {v} vs csv {want}");
        }
    };
    expect("train/policy_gradient_loss", cols["policy_loss"].clone());
    expect("train/value_loss", cols["value_loss"].clone());
    expect("train/entropy_loss", cols["entropy"].iter().map(|e| -e).collect());
    expect("train/approx_kl", cols["approx_kl"].clone());
    expect("train/clip_fraction", cols["clipfrac"].clone());
    expect("train/explained_variance", cols["explained_variance"].clone());
    expect("time/fps", cols["sps"].clone());
    let lr = &scalars["train/learning_rate"];
    assert_eq!(lr.len(), steps.len(), "{what}: one learning rate per update");
    // CartPole's rl-zoo schedule `lin_1e-3`, at the progress remaining after the update's rollout.
    assert_eq!(
        lr.iter().map(|p| p.0).collect::<Vec<_>>(),
        steps,
        "{what}: learning rate steps"
    );
    for &(step, v) in lr {
        let want = 1e-3 * (1.0 - step as f64 / 2048.0);
        assert!(
            (v - want).abs() <= 1e-9,
            "{what}: learning rate at {step}: {v} vs {want}"
        );
    }
    // The episode figures start with the first finished episode, as SB3's do.
    for (tag, col) in [
        ("rollout/ep_rew_mean", "ep_return_mean"),
        ("rollout/ep_len_mean", "ep_len_mean"),
    ] {
        let logged: Vec<(i64, f64)> = steps
            .iter()
            .zip(&cols[col])
            .filter(|(_, v)| !v.is_nan())
            .map(|(&s, &v)| (s, v as f32 as f64))
            .collect();
        let got = &scalars[tag];
        assert_eq!(
            got.len(),
            logged.len(),
            "{what}: {tag}: one per update after the first episode"
        );
        for (g, w) in got.iter().zip(&logged) {
            assert!(g.0 == w.0 && close(g.1, w.1), "{what}: {tag}: {g:?} vs csv {w:?}");
        }
    }
}

#[test]
fn in_process_run_writes_sb3_scalars_tensorboard_reads() {
    let dir = scratch_dir("tb-inproc");
    train(&dir, &CARTPOLE_PPO);
    assert_eq!(events_files(&dir), 1, "one events file per run");
    assert_matches_csv(&dir, "in-process");
}

#[test]
fn distributed_run_writes_sb3_scalars_tensorboard_reads() {
    let dir = scratch_dir("tb-dist");
    let (mut proc, _) = start_learner(
        &dir,
        "127.0.0.1:0",
        &[&CARTPOLE_PPO[..], &["--local-actors", "1"]].concat(),
    );
    wait_finished(&mut proc, Duration::from_secs(120), &dir);
    assert_matches_csv(&dir, "distributed");
}

/// A resumed run adds its own events file beside the first (they are named by the second they
/// were opened in), and TensorBoard reads the two as one run with each update once.
#[test]
fn resumed_run_adds_an_events_file_and_reads_as_one_run() {
    let dir = scratch_dir("tb-resume");
    train(&dir, &[&CARTPOLE_PPO[..], &["--stop-at", "1024"]].concat());
    std::thread::sleep(Duration::from_millis(1100));
    train(&dir, &["--resume", dir.to_str().unwrap()]);
    assert_eq!(events_files(&dir), 2, "one events file per start");
    assert_matches_csv(&dir, "resumed");
}
