//! `--resume` continues bit-for-bit: stopping at half the budget and resuming gives the same
//! parameters, optimiser state and progress rows as one uninterrupted run.
use soap_tests::{learner, scratch_dir};
use std::path::Path;

fn train(dir: &Path, extra: &[&str]) {
    let mut args = vec!["--run-dir", dir.to_str().unwrap(), "--quiet"];
    args.extend_from_slice(extra);
    let out = learner(&args);
    assert!(
        out.status.success(),
        "learner {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// progress.csv's rows without the wall-clock `sps` column, which legitimately differs.
fn progress_without_sps(dir: &Path) -> Vec<Vec<String>> {
    let mut reader = csv::Reader::from_path(dir.join("progress.csv")).expect("progress.csv");
    let sps = reader
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "sps")
        .expect("an sps column");
    reader
        .records()
        .map(|r| {
            r.unwrap()
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != sps)
                .map(|(_, c)| c.to_string())
                .collect()
        })
        .collect()
}

fn resume_is_bit_exact(env: &str, algo: &str, total: &str, half: &str) {
    let base = ["--env", env, "--algo", algo, "--seed", "5", "--total-steps", total];
    let straight = scratch_dir(&format!("straight-{env}-{algo}"));
    train(&straight, &base);

    let split = scratch_dir(&format!("split-{env}-{algo}"));
    let mut first = base.to_vec();
    first.extend_from_slice(&["--stop-at", half]);
    train(&split, &first);
    let s = soap_tests::summary(&split);
    assert!(
        s["env_steps"].as_u64().unwrap() < total.parse::<u64>().unwrap(),
        "stopped early"
    );
    let acted_before = s["time"]["acting_s"].as_f64().expect("summary.json time.acting_s");
    train(&split, &["--resume", split.to_str().unwrap()]);
    let acted_after = soap_tests::summary(&split)["time"]["acting_s"].as_f64().unwrap();
    assert!(
        acted_after > acted_before,
        "the resumed run's phase times add to the checkpoint's: {acted_before} then {acted_after}"
    );

    for file in ["model.safetensors", "optimizer.safetensors"] {
        let a = std::fs::read(straight.join("checkpoint").join(file)).unwrap();
        let b = std::fs::read(split.join("checkpoint").join(file)).unwrap();
        assert!(a == b, "{file} differs between the straight and the resumed run");
    }
    assert_eq!(progress_without_sps(&straight), progress_without_sps(&split));
}

#[test]
fn resume_continues_bit_for_bit_soap_corridor() {
    resume_is_bit_exact("corridor-l3", "soap", "2048", "1024");
}

#[test]
fn resume_continues_bit_for_bit_ppo_cartpole() {
    // CartPole has linear lr/clip schedules, 8 envs and truncation: all must survive a resume.
    resume_is_bit_exact("CartPole-v1", "ppo", "4096", "2048");
}

#[cfg(feature = "mujoco")]
#[test]
fn resume_continues_bit_for_bit_soap_hopper() {
    // MuJoCo state, early terminations and the VecNormalize statistics must survive a resume.
    resume_is_bit_exact("Hopper-v5", "soap", "4096", "2048");
}

#[test]
fn resume_continues_bit_for_bit_ppo_lstm_cartpole() {
    // Episodes run across chunk and checkpoint boundaries, so each env's LSTM state (and the
    // normaliser of rl-zoo's ppo_lstm entry) must survive a resume (docs/comparison-algorithms.md, "Recurrent acting
    // and state0").
    resume_is_bit_exact("CartPole-v1", "ppo-lstm", "2048", "1024");
}

/// A crash can leave progress.csv with a torn last row, and a run dir may hold links planted
/// where the learner writes: a resume drops the torn row (no row lost or duplicated against an
/// uninterrupted run), and replaces the links with its own files instead of writing through
/// them (ARCHITECTURE.md, "Faults").
#[test]
fn a_resume_survives_a_torn_progress_row_and_writes_through_no_link() {
    let base = [
        "--env",
        "corridor-l3",
        "--algo",
        "soap",
        "--seed",
        "5",
        "--total-steps",
        "8000",
    ];
    let straight = scratch_dir("torn-straight");
    train(&straight, &base);

    let split = scratch_dir("torn-split");
    let mut first = base.to_vec();
    first.extend_from_slice(&["--stop-at", "4000"]);
    train(&split, &first);
    // The row a crash cut short, without its newline.
    let progress = split.join("progress.csv");
    let mut text = std::fs::read_to_string(&progress).unwrap();
    text.push_str("4096,64,97,0.3");
    std::fs::write(&progress, text).unwrap();
    let outside = scratch_dir("torn-outside");
    for name in ["summary.json", "config.toml"] {
        let target = outside.join(name);
        std::fs::copy(split.join(name), &target).unwrap();
        std::fs::remove_file(split.join(name)).unwrap();
        std::os::unix::fs::symlink(&target, split.join(name)).unwrap();
    }
    let before: Vec<String> = ["summary.json", "config.toml"]
        .iter()
        .map(|n| std::fs::read_to_string(outside.join(n)).unwrap())
        .collect();

    train(&split, &["--resume", split.to_str().unwrap()]);
    assert_eq!(progress_without_sps(&straight), progress_without_sps(&split));
    for (name, was) in ["summary.json", "config.toml"].iter().zip(&before) {
        let path = split.join(name);
        assert!(
            !std::fs::symlink_metadata(&path).unwrap().file_type().is_symlink(),
            "{name} is a file now"
        );
        assert_eq!(
            &std::fs::read_to_string(outside.join(name)).unwrap(),
            was,
            "the link's target is untouched"
        );
    }
    assert!(!split.join("progress.csv.tmp").exists());
}
