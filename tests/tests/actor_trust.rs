//! ARCHITECTURE.md, "The trust model": an actor runs the Python a learner's config names (a
//! `gym:` env id, its imports and wrappers) only for a learner it trusts. Against a learner on
//! loopback, `--distrust-loopback` makes the actor treat it as any unverified learner: it
//! refuses the `gym:` run before importing anything (exit 2, one line naming the flag, the
//! learner told why), joins once the env id is allowed by name, and joins a native-env run
//! without any flag.
#![cfg(feature = "gym")]

use soap_tests::bin;
use soap_tests::cluster::{start_learner, status, wait_finished, wait_until, Proc};
use soap_tests::scratch_dir;
use std::process::{Command, Stdio};
use std::time::Duration;

/// `actor --connect URL ARGS...` with its stderr in `log`.
fn actor(url: &str, args: &[&str], log: &std::path::Path) -> Proc {
    let child = Command::new(bin("actor"))
        .args(["--connect", url, "--give-up-after", "60"])
        .args(args)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).expect("actor log"))
        .spawn()
        .expect("spawn actor");
    Proc { child }
}

#[test]
fn an_unverified_learner_gets_no_python_run_unless_the_actor_allows_it() {
    let dir = scratch_dir("actor-trust");
    let run = dir.join("gym-run");
    let gym_args = [
        "--env",
        "gym:CartPole-v1",
        "--total-steps",
        "640",
        "--set",
        "ppo.n_envs=1",
    ];
    let (mut learner, url) = start_learner(&run, "127.0.0.1:0", &gym_args);

    let refused_log = dir.join("refused.log");
    let mut refused = actor(&url, &["--distrust-loopback"], &refused_log);
    let code = refused.wait_exit(Duration::from_secs(60));
    let log = std::fs::read_to_string(&refused_log).unwrap();
    assert_eq!(code, Some(2), "refused actor's exit code; its log: {log}");
    let line = log
        .lines()
        .find(|l| l.contains("not verified"))
        .unwrap_or_else(|| panic!("no refusal line: {log}"));
    assert!(
        line.contains("--allow-learner-python") && line.contains("env gym:CartPole-v1"),
        "{line}"
    );
    // The learner was told why and freed the slot.
    wait_until(Duration::from_secs(20), "the refused actor's left_reason", || {
        status(&url).is_some_and(|s| s.to_string().contains("not verified"))
    });

    let allowed_log = dir.join("allowed.log");
    let _allowed = actor(
        &url,
        &["--distrust-loopback", "--allow-learner-python", "gym:CartPole-v1"],
        &allowed_log,
    );
    wait_finished(&mut learner, Duration::from_secs(120), &run);

    // A native env names no Python: a distrusting actor joins it as it is.
    let native = dir.join("native-run");
    let (mut learner, url) = start_learner(
        &native,
        "127.0.0.1:0",
        &["--env", "corridor-l3", "--total-steps", "640", "--set", "ppo.n_envs=1"],
    );
    let _native_actor = actor(&url, &["--distrust-loopback"], &dir.join("native.log"));
    wait_finished(&mut learner, Duration::from_secs(120), &native);
}
