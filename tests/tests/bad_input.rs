//! Bad input to the learner CLI: one line naming the problem on stderr, exit code 2, no run.
use soap_tests::{learner, scratch_dir};

fn assert_usage_error(args: &[&str], needle: &str) {
    let out = learner(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "args {args:?}: stderr {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line expected, got: {stderr}");
    assert!(stderr.contains(needle), "stderr should name {needle:?}: {stderr}");
}

#[test]
fn unknown_env_id() {
    assert_usage_error(&["--env", "corridor-lx", "--algo", "soap"], "corridor-lx");
    assert_usage_error(&["--env", "Pong-v42"], "Pong-v42");
}

#[test]
fn unknown_algo() {
    assert_usage_error(&["--env", "corridor-l3", "--algo", "dqn"], "dqn");
}

#[test]
fn malformed_config_file() {
    let dir = scratch_dir("bad-config");
    let bad = dir.join("broken.toml");
    std::fs::write(&bad, "env = \"corridor-l3\"\n[ppo\nn_steps = 64\n").unwrap();
    assert_usage_error(&["--config", bad.to_str().unwrap()], "broken.toml");

    let typo = dir.join("typo.toml");
    std::fs::write(&typo, "env = \"corridor-l3\"\n[ppo]\nn_stepz = 64\n").unwrap();
    assert_usage_error(&["--config", typo.to_str().unwrap()], "n_stepz");

    let yaml = dir.join("bad.yaml");
    std::fs::write(&yaml, "env: [unclosed\n").unwrap();
    assert_usage_error(&["--config", yaml.to_str().unwrap()], "bad.yaml");

    let missing = dir.join("absent.toml");
    assert_usage_error(&["--config", missing.to_str().unwrap()], "absent.toml");
    assert_usage_error(&["--env", "corridor-l3", "--set", "ppo.gamma=2"], "gamma");
    assert_usage_error(
        &["--env", "corridor-l3", "--set", "ppo.net_arch=[32]"],
        "model.net_arch",
    );
    assert_usage_error(&["--env", "corridor-l3", "--set", "model.activation=gelu"], "gelu");
    assert!(!dir.join("summary.json").exists());
}

/// `--device cuda` in a build without candle's CUDA backend (the suite's build) names the
/// rebuild; an unknown device is refused by the parser with the accepted names.
#[test]
fn device_without_cuda_or_unknown() {
    let dir = scratch_dir("bad-device");
    let run_dir = dir.join("run");
    let run = run_dir.to_str().unwrap();
    assert_usage_error(
        &["--env", "corridor-l3", "--device", "cuda", "--run-dir", run],
        "--features cuda",
    );
    assert!(!run_dir.join("summary.json").exists());
    let out = learner(&["--env", "corridor-l3", "--device", "tpu", "--run-dir", run]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("expected cpu, cuda or cuda:N"), "{stderr}");
}

#[test]
fn print_config_shows_the_paper_defaults() {
    let out = learner(&["--env", "CartPole-v1", "--algo", "ppo", "--print-config"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for line in [
        "n_envs = 8",
        "n_steps = 32",
        "gamma = 0.98",
        "learning_rate = \"lin_0.001\"",
        "[model]",
        "activation = \"tanh\"",
        "ortho_init = true",
        "pi = [64, 64]",
    ] {
        assert!(text.contains(line), "missing {line} in\n{text}");
    }
}
