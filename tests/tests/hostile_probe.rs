//! The independent hostile client (`tests/probe/hostile_probe.py`) against a real learner: it
//! learns the API from server reflection alone, sends bad and hostile input, and fails on any
//! probe answered with another gRPC code than a hardened learner gives, on a learner that is
//! not healthy afterwards, or on poisoned figures or a weights version moved by bad input.
//!
//! The Python is the venv's (`.build/venv`, with grpcio from `make py-tools`, which `make test`
//! runs). Without the venv the test says so and skips; with it, the probe must pass.
use soap_tests::cluster::start_learner;
use soap_tests::wire::random_token;
use soap_tests::{corridor_l3_soap, scratch_dir, venv_python, workspace_root};
use std::process::Command;
use std::time::{Duration, Instant};

#[test]
fn hostile_probe_is_refused_precisely_and_leaves_the_learner_healthy() {
    let root = workspace_root();
    let Some(python) = venv_python("hostile_probe") else {
        return;
    };
    let dir = scratch_dir("hostile-probe");
    // Random per run, so nothing in the repository could match it.
    let token = random_token("probe");
    // Async with 4 envs: one actor's chunk is a quarter of an update, so the probe's few
    // well-formed chunks cannot move the weights version; only accepted bad input could.
    let args = corridor_l3_soap(&[
        "--seed",
        "1",
        "--total-steps",
        "10000000",
        "--async",
        "--set",
        "ppo.n_envs=4",
        "--no-shm",
        "--actor-timeout",
        "120",
        "--token",
        &token,
    ]);
    let (mut learner, url) = start_learner(&dir, "127.0.0.1:0", &args);
    let started = Instant::now();
    let out = Command::new(&python)
        .arg(root.join("tests").join("probe").join("hostile_probe.py"))
        .arg(&url)
        .arg(&token)
        .env("PYTHONDONTWRITEBYTECODE", "1")
        .output()
        .expect("run the venv's python");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}");
    if !stderr.is_empty() {
        println!("probe stderr:\n{stderr}");
    }
    println!("probe took {:.1} s", started.elapsed().as_secs_f64());
    assert_eq!(
        learner.wait_exit(Duration::from_millis(10)),
        None,
        "the learner died under the probe; see {}",
        dir.with_extension("learner.log").display()
    );
    assert!(
        stdout
            .lines()
            .any(|l| l.ends_with(" failed") && l.contains(" passed, ")),
        "the probe printed no summary line (it did not run to the end)"
    );
    assert!(
        out.status.success(),
        "hostile probe reported mismatches (exit {:?}); lines marked MISMATCH above",
        out.status.code()
    );
    // After all of it the run still checkpoints and resumes: SIGTERM, then continue two
    // updates further with a local actor.
    learner.signal("TERM");
    assert_eq!(
        learner.wait_exit(Duration::from_secs(20)),
        Some(0),
        "SIGTERM after the probe"
    );
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("checkpoint/state.json")).expect("a checkpoint")).unwrap();
    let (steps, updates) = (state["env_steps"].as_u64().unwrap(), state["updates"].as_u64().unwrap());
    let total = (steps + 2 * 4 * 64).to_string();
    let resume = [
        "--resume",
        dir.to_str().unwrap(),
        "--async",
        "--local-actors",
        "1",
        "--token",
        &token,
        "--total-steps",
        &total,
    ];
    let (mut resumed, _) = start_learner(&dir, "127.0.0.1:0", &resume);
    soap_tests::cluster::wait_finished(&mut resumed, Duration::from_secs(120), &dir);
    let summary = soap_tests::summary(&dir);
    assert!(
        summary["updates"].as_u64().unwrap() >= updates + 2,
        "resumed and trained: {summary}"
    );
}
