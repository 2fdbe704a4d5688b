//! `learner export` (ARCHITECTURE.md, "Exporting a policy"): onnxruntime runs the exported
//! graph of every algorithm family over a 500-step trajectory our own acting mirror recorded
//! (`--reference`) and reproduces its outputs within 1e-5 (relative to max(1, |value|): a value of
//! 30 is held by float32 only to 2e-6) and its greedy actions; the Python
//! package (`python/`, `soap_rl`) then plays agents with SB3's `predict` and gets exactly the
//! returns `learner eval` reports.
use soap_tests::{bin, scratch_dir, train, venv_python, workspace_root};
use std::path::Path;
use std::process::Command;

/// Largest tolerated difference between onnxruntime's and our outputs, relative to
/// max(1, |ours|).
const TOLERANCE: f64 = 1e-5;

/// Exports the run in `dir` with a reference trajectory and checks it under onnxruntime.
fn export_and_check(python: &Path, dir: &Path) -> serde_json::Value {
    let run = dir.to_str().unwrap();
    let reference = dir.join("reference.safetensors");
    let out = Command::new(bin("learner"))
        .args(["export", "--run-dir", run, "--reference", reference.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let script = workspace_root().join("tests/python/check_onnx.py");
    let out = Command::new(python)
        .arg(script)
        .arg(dir.join("policy.onnx"))
        .arg(&reference)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON line");
    eprintln!("{report}");
    assert_eq!(report["steps"], 500, "{report}");
    for (output, diff) in report["max_rel"].as_object().unwrap() {
        let diff = diff.as_f64().unwrap();
        assert!(diff <= TOLERANCE, "{output}: max relative difference {diff} ({report})");
    }
    assert_eq!(report["greedy_actions_equal"], true, "{report}");
    assert_eq!(report["free_running_actions_equal"], true, "{report}");
    report
}

/// Trains `env`/`algo` for `steps` with `extra` flags, then exports and checks it.
fn check_family(tag: &str, env: &str, algo: &str, steps: &str, extra: &[&str]) {
    let Some(python) = venv_python("ONNX export check") else {
        return;
    };
    let dir = scratch_dir(tag);
    let mut args = vec!["--env", env, "--algo", algo, "--seed", "1", "--total-steps", steps];
    args.extend_from_slice(extra);
    train(&dir, &args);
    let report = export_and_check(&python, &dir);
    assert_eq!(report["algo"], algo, "{report}");
}

#[test]
fn corridor_soap_ppoem_and_ppo_graphs_reproduce_the_acting_mirror() {
    for algo in ["soap", "ppoem", "ppo"] {
        check_family(&format!("onnx-corridor-{algo}"), "corridor-l3", algo, "4096", &[]);
    }
}

#[test]
fn corridor_ppoc_dac_and_the_ppoc_variant_graphs_reproduce_the_acting_mirror() {
    check_family("onnx-corridor-ppoc", "corridor-l3", "ppoc", "4096", &[]);
    check_family("onnx-corridor-dac", "corridor-l3", "dac", "4096", &[]);
    let variant = ["--set", "options.ppoc_variant=soap-rl"];
    check_family("onnx-corridor-ppoc-variant", "corridor-l3", "ppoc", "4096", &variant);
}

#[test]
fn corridor_ppo_lstm_graph_reproduces_the_acting_mirror() {
    check_family("onnx-corridor-lstm", "corridor-l3", "ppo-lstm", "4096", &[]);
}

#[test]
fn cartpole_soap_graph_reproduces_the_acting_mirror() {
    check_family("onnx-cartpole-soap", "CartPole-v1", "soap", "4096", &[]);
}

/// Continuous actions with the observation normaliser folded in (HalfCheetah's rl-zoo settings
/// normalise). PPO-LSTM's update runs on candle, slowly at 256×256: one short rollout is enough
/// to have a checkpoint.
#[cfg(feature = "mujoco")]
#[test]
fn halfcheetah_soap_dac_and_ppo_lstm_graphs_reproduce_the_acting_mirror() {
    let short = ["--set", "ppo.n_steps=256"];
    for algo in ["soap", "dac"] {
        check_family(&format!("onnx-cheetah-{algo}"), "HalfCheetah-v5", algo, "2048", &short);
    }
    let one_update = ["--set", "ppo.n_steps=128", "--set", "ppo.n_epochs=1"];
    check_family(
        "onnx-cheetah-ppo-lstm",
        "HalfCheetah-v5",
        "ppo-lstm",
        "128",
        &one_update,
    );
}

/// The NatureCNN on Atari frames.
#[cfg(feature = "gym")]
#[test]
fn breakout_soap_graph_reproduces_the_acting_mirror() {
    let two_envs = ["--set", "ppo.n_envs=2"];
    check_family(
        "onnx-breakout-soap",
        "gym:BreakoutNoFrameskip-v4",
        "soap",
        "1024",
        &two_envs,
    );
}

/// Plays `dir`'s agent from Python (`tests/python/eval_predict.py`) and with `learner eval` on
/// the same seed, and returns both lists of returns and the Python report.
fn python_and_learner_returns(python: &Path, dir: &Path, episodes: &str, seed: &str) -> (serde_json::Value, Vec<f64>) {
    let run = dir.to_str().unwrap();
    let out = Command::new(bin("learner"))
        .args(["eval", "--run-dir", run, "--episodes", episodes, "--seed", seed])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let eval: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("eval.json")).unwrap()).unwrap();
    let learner: Vec<f64> = eval["returns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let reference = dir.join("reference.safetensors");
    let script = workspace_root().join("tests/python/eval_predict.py");
    let out = Command::new(python)
        .arg(script)
        .args([run, episodes, seed])
        .arg(&reference)
        // `soap_rl.load` exports the run itself when policy.onnx is missing.
        .env("SOAP_LEARNER", bin("learner"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON line");
    (report, learner)
}

#[test]
fn python_predict_plays_exactly_the_episodes_of_learner_eval() {
    let Some(python) = venv_python("Python package evaluation") else {
        return;
    };
    // A SOAP agent that solves corridor-l3, a memoryless PPO agent whose returns follow the
    // corridor's targets, and a CartPole PPO agent whose episodes differ in length.
    let runs = [
        ("py-corridor-soap", "corridor-l3", "soap", "4096"),
        ("py-corridor-ppo", "corridor-l3", "ppo", "4096"),
        ("py-cartpole-ppo", "CartPole-v1", "ppo", "20000"),
    ];
    for (tag, env, algo, steps) in runs {
        let dir = scratch_dir(tag);
        train(
            &dir,
            &["--env", env, "--algo", algo, "--seed", "1", "--total-steps", steps],
        );
        python_plays_learner_evals_episodes(&python, &dir, "500", "20");
        assert!(dir.join("policy.onnx").exists(), "load() exported the run");
    }
}

/// An Atari game from Python: `Agent.make_env` gives the learner's preprocessing (the bridge's
/// own `AtariGame`) and frame stack, and the game scores equal `learner eval`'s.
#[cfg(feature = "gym")]
#[test]
fn python_predict_plays_learner_evals_breakout_game() {
    let Some(python) = venv_python("Python package Atari evaluation") else {
        return;
    };
    let dir = scratch_dir("py-breakout-ppo");
    let args = ["--env", "gym:BreakoutNoFrameskip-v4", "--algo", "ppo", "--seed", "1"];
    train(
        &dir,
        &[&args[..], &["--total-steps", "1024", "--set", "ppo.n_envs=2"]].concat(),
    );
    python_plays_learner_evals_episodes(&python, &dir, "300", "2");
}

/// Records a reference trajectory of `steps` for the env replay (the graph goes elsewhere, so
/// `soap_rl.load` exports the run itself), then plays `episodes` from Python and with
/// `learner eval` on seed 7: the same returns, and the Python env replays the Rust env.
fn python_plays_learner_evals_episodes(python: &Path, dir: &Path, steps: &str, episodes: &str) {
    let reference = dir.join("reference.safetensors");
    let out = Command::new(bin("learner"))
        .args(["export", "--run-dir", dir.to_str().unwrap(), "--out"])
        .arg(dir.join("unused.onnx"))
        .args(["--reference", reference.to_str().unwrap(), "--reference-steps", steps])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (report, learner) = python_and_learner_returns(python, dir, episodes, "7");
    eprintln!("{}: learner eval {learner:?}; python {report}", dir.display());
    let python_returns: Vec<f64> = report["returns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(python_returns, learner, "{report}");
    assert_eq!(
        report["replay_obs_equal"], true,
        "the Python env replays the Rust env ({report})"
    );
}

#[test]
fn export_without_a_checkpoint_names_the_problem() {
    let dir = scratch_dir("onnx-missing");
    let out = Command::new(bin("learner"))
        .args(["export", "--run-dir", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no checkpoint"), "{err}");
}
