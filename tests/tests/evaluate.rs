//! `learner eval`: the deterministic policy of a checkpoint (ARCHITECTURE.md, "Deterministic evaluation"). A SOAP
//! agent that
//! learned corridor-l3 solves every episode when it acts greedily on the mixture while still
//! tracking ζ, i.e. it remembers the colour it saw at the start.
use soap_tests::{bin, corridor_l3_soap, scratch_dir, train};

#[test]
fn deterministic_eval_of_a_learned_corridor_agent_solves_every_episode() {
    let dir = scratch_dir("eval-corridor");
    let run = dir.to_str().unwrap();
    train(&dir, &corridor_l3_soap(&["--seed", "1"]));
    let out = std::process::Command::new(bin("learner"))
        .args(["eval", "--run-dir", run, "--episodes", "40"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("eval.json")).unwrap()).unwrap();
    assert_eq!(report["episodes"], 40);
    assert_eq!(report["deterministic"], true);
    // Both targets occur in 40 episodes, so only a policy with memory gets +1 on each.
    assert_eq!(report["return_mean"].as_f64(), Some(1.0), "{report}");
    assert_eq!(report["len_mean"].as_f64(), Some(4.0));
}

#[test]
fn eval_without_a_checkpoint_names_the_problem() {
    let dir = scratch_dir("eval-missing");
    let out = std::process::Command::new(bin("learner"))
        .args(["eval", "--run-dir", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no checkpoint"), "{err}");
}
