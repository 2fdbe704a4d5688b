//! Faults a distributed run survives (ARCHITECTURE.md, "Faults"), with real processes on 127.0.0.1: an actor
//! killed mid-run and restarted, the learner killed and restarted with `--resume`, and
//! SIGTERM shutting everything down with a final checkpoint.
use serde_json::Value;
use soap_tests::cluster::{start_actor, start_learner, status, wait_finished, wait_until, Proc};
use soap_tests::{scratch_dir, summary};
use std::path::Path;
use std::time::Duration;

/// PPO on CartPole with two envs, one per actor in these runs.
const CARTPOLE_2_ENVS: [&str; 8] = [
    "--env",
    "CartPole-v1",
    "--algo",
    "ppo",
    "--seed",
    "1",
    "--set",
    "ppo.n_envs=2",
];

fn actors(s: &Value) -> &Vec<Value> {
    s["actors"].as_array().expect("actors array")
}

fn connected(s: &Value) -> usize {
    actors(s).iter().filter(|a| a["connected"] == true).count()
}

/// Whether the connected actor `name` has sent more than two chunks.
fn contributing(s: &Value, name: &str) -> bool {
    actors(s)
        .iter()
        .any(|a| a["name"] == name && a["connected"] == true && a["chunks"].as_u64() > Some(2))
}

/// Waits until two actors have each sent more than two chunks.
fn wait_both_contributing(url: &str) {
    wait_until(Duration::from_secs(60), "both actors contributing", || {
        status(url).is_some_and(|s| actors(&s).iter().filter(|a| a["chunks"].as_u64() > Some(2)).count() == 2)
    });
}

/// Waits until the run has taken 2,000 more env steps than now; `what` names it on timeout.
fn wait_training_goes_on(url: &str, what: &str) {
    let before = status(url).unwrap()["env_steps"].as_u64().unwrap();
    wait_until(Duration::from_secs(60), what, || {
        status(url).is_some_and(|s| s["env_steps"].as_u64().unwrap() > before + 2000)
    });
}

/// Waits for the learner to finish at least `steps` env steps, then for each remaining actor
/// to hear that training is over and exit cleanly.
fn wait_run_completes(learner: &mut Proc, dir: &Path, steps: u64, remaining: [&mut Proc; 2]) {
    wait_finished(learner, Duration::from_secs(300), dir);
    assert!(summary(dir)["env_steps"].as_u64().unwrap() >= steps);
    for actor in remaining {
        assert_eq!(actor.wait_exit(Duration::from_secs(15)), Some(0));
    }
}

/// `kill -9` of one actor: the learner marks it lost and trains on with the other; a new
/// actor registers and contributes; the run completes.
#[test]
fn killed_actor_is_survived_and_a_restarted_one_contributes() {
    let dir = scratch_dir("fault-actor");
    let mut args = CARTPOLE_2_ENVS.to_vec();
    args.extend_from_slice(&["--async", "--actor-timeout", "2", "--total-steps", "60000"]);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    let mut victim = start_actor(&url, &["--envs", "1", "--transport", "grpc", "--name", "victim"]);
    let mut survivor = start_actor(&url, &["--envs", "1", "--transport", "shm", "--name", "survivor"]);
    wait_both_contributing(&url);
    victim.kill();
    wait_until(Duration::from_secs(30), "the lost actor in status", || {
        status(&url).is_some_and(|s| s["lost_actors"] == 1 && connected(&s) == 1)
    });
    wait_training_goes_on(&url, "training to go on with one actor");

    let mut replacement = start_actor(&url, &["--envs", "1", "--transport", "grpc", "--name", "replacement"]);
    wait_until(Duration::from_secs(60), "the restarted actor contributing", || {
        status(&url).is_some_and(|s| contributing(&s, "replacement"))
    });
    // Both hear that training is over and exit cleanly.
    wait_run_completes(&mut l, &dir, 60_000, [&mut survivor, &mut replacement]);
}

/// An async 40k-step CartPole PPO run with a checkpoint every 2 updates, and one actor over
/// each transport: the learner, its URL and address, and the shm and gRPC actors.
fn async_run_with_two_actors(dir: &Path) -> (Proc, String, String, Proc, Proc) {
    let mut args = CARTPOLE_2_ENVS.to_vec();
    args.extend_from_slice(&[
        "--async",
        "--actor-timeout",
        "3",
        "--total-steps",
        "40000",
        "--checkpoint-every",
        "2",
    ]);
    let (l, url) = start_learner(dir, "127.0.0.1:0", &args);
    let addr = url.trim_start_matches("http://").to_string();
    let a = start_actor(&url, &["--envs", "1", "--transport", "shm"]);
    let b = start_actor(&url, &["--envs", "1", "--transport", "grpc"]);
    (l, url, addr, a, b)
}

/// `kill -9` of the learner: restarted with `--resume` on the same address it continues from
/// its checkpoint, and the running actors reconnect by themselves.
#[test]
fn killed_learner_resumes_and_actors_reconnect() {
    let dir = scratch_dir("fault-learner");
    let (mut l, url, addr, mut a, mut b) = async_run_with_two_actors(&dir);
    wait_until(Duration::from_secs(60), "a few checkpoints", || {
        status(&url).is_some_and(|s| s["checkpoints"].as_u64() >= Some(2))
    });
    l.kill();
    let state: Value = serde_json::from_slice(&std::fs::read(dir.join("checkpoint/state.json")).unwrap()).unwrap();
    let saved_updates = state["updates"].as_u64().unwrap();
    assert!(saved_updates >= 4);

    let (mut l2, url2) = start_learner(
        &dir,
        &addr,
        &["--resume", dir.to_str().unwrap(), "--async", "--actor-timeout", "3"],
    );
    assert_eq!(url2, url);
    wait_until(Duration::from_secs(60), "both actors back", || {
        status(&url).is_some_and(|s| connected(&s) == 2)
    });
    let s = status(&url).unwrap();
    assert!(
        s["updates"].as_u64().unwrap() >= saved_updates,
        "resumed from the checkpoint: {s}"
    );
    wait_finished(&mut l2, Duration::from_secs(300), &dir);
    let done = summary(&dir);
    assert!(done["env_steps"].as_u64().unwrap() >= 40_000);
    assert!(done["updates"].as_u64().unwrap() > saved_updates);
    // The actors hear that training is over and exit cleanly.
    assert_eq!(a.wait_exit(Duration::from_secs(15)), Some(0));
    assert_eq!(b.wait_exit(Duration::from_secs(15)), Some(0));
}

/// SIGTERM of a learner before its run is over: a stop is not the end, so its remote actors are
/// not told the run is over; they keep reconnecting, the learner restarted with `--resume` on
/// the same address gets them back and finishes, and only then do they exit 0. (They used to
/// hear "finished" and exit, so a restarted learner, or one that stopped on a full disk, had no
/// actors left.)
#[test]
fn a_stopped_learner_keeps_its_actors_for_the_restart() {
    let dir = scratch_dir("fault-stop-restart");
    let (mut l, url, addr, mut a, mut b) = async_run_with_two_actors(&dir);
    wait_both_contributing(&url);
    l.signal("TERM");
    assert_eq!(
        l.wait_exit(Duration::from_secs(20)),
        Some(0),
        "the learner stops on SIGTERM"
    );
    assert!(
        summary(&dir)["env_steps"].as_u64().unwrap() < 40_000,
        "stopped before the end"
    );
    std::thread::sleep(Duration::from_secs(3));
    assert_eq!(
        a.wait_exit(Duration::from_millis(100)),
        None,
        "the shm actor waits for the learner"
    );
    assert_eq!(
        b.wait_exit(Duration::from_millis(100)),
        None,
        "the gRPC actor waits for the learner"
    );

    let (mut l2, _) = start_learner(
        &dir,
        &addr,
        &["--resume", dir.to_str().unwrap(), "--async", "--actor-timeout", "3"],
    );
    wait_run_completes(&mut l2, &dir, 40_000, [&mut a, &mut b]);
}

/// SIGTERM: the learner stops promptly, writes a final checkpoint and its local actors exit.
#[test]
fn sigterm_stops_learner_and_actors_with_a_checkpoint() {
    let dir = scratch_dir("fault-sigterm");
    let args = [
        "--env",
        "corridor-l20",
        "--algo",
        "soap",
        "--seed",
        "1",
        "--total-steps",
        "10000000",
        "--set",
        "ppo.n_envs=2",
        "--local-actors",
        "2",
    ];
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    wait_until(Duration::from_secs(60), "training under way", || {
        status(&url).is_some_and(|s| s["updates"].as_u64() > Some(5) && connected(&s) == 2)
    });
    let pids: Vec<String> = std::fs::read_dir("/proc")
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            std::fs::read_to_string(e.path().join("cmdline")).is_ok_and(|c| c.contains(&url) && c.contains("actor"))
        })
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect();
    assert_eq!(pids.len(), 2, "two local actor processes");
    l.signal("TERM");
    assert_eq!(
        l.wait_exit(Duration::from_secs(20)),
        Some(0),
        "learner exits cleanly on SIGTERM"
    );
    let state: Value = serde_json::from_slice(&std::fs::read(dir.join("checkpoint/state.json")).unwrap()).unwrap();
    assert!(state["updates"].as_u64().unwrap() > 5);
    wait_until(Duration::from_secs(10), "local actors gone", || {
        pids.iter().all(|p| {
            !std::path::Path::new(&format!("/proc/{p}/cmdline")).exists()
                || std::fs::read_to_string(format!("/proc/{p}/stat")).is_ok_and(|s| s.contains(") Z "))
        })
    });
}

/// Sync mode, `kill -9` of the gRPC actor: the shm survivor adopts the lost env slot (fresh
/// envs for it) within --actor-timeout, Status shows it holding both, the run goes on; an actor
/// that registers later without --envs takes the slot back, and the run completes.
#[test]
fn killed_actor_in_a_sync_run_is_covered_by_the_survivor() {
    let dir = scratch_dir("fault-sync-actor");
    let mut args = CARTPOLE_2_ENVS.to_vec();
    args.extend_from_slice(&[
        "--set",
        "ppo.n_steps=128",
        "--total-steps",
        "40000",
        "--actor-timeout",
        "2",
    ]);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    let mut victim = start_actor(&url, &["--envs", "1", "--transport", "grpc", "--name", "victim"]);
    let mut survivor = start_actor(&url, &["--envs", "1", "--transport", "shm", "--name", "survivor"]);
    wait_both_contributing(&url);
    victim.kill();
    let held = |s: &Value, name: &str| {
        actors(s)
            .iter()
            .find(|a| a["name"] == name && a["connected"] == true)
            .map_or(0, |a| a["slices"].as_array().map_or(0, |v| v.len()))
    };
    wait_until(Duration::from_secs(20), "the survivor holding both slots", || {
        status(&url).is_some_and(|s| s["lost_actors"] == 1 && held(&s, "survivor") == 2)
    });
    wait_training_goes_on(&url, "sync training to go on with one actor");
    let mut newcomer = start_actor(&url, &["--transport", "grpc", "--name", "newcomer"]);
    wait_until(Duration::from_secs(60), "the newcomer taking its slot back", || {
        status(&url).is_some_and(|s| held(&s, "survivor") == 1 && contributing(&s, "newcomer"))
    });
    wait_run_completes(&mut l, &dir, 40_000, [&mut survivor, &mut newcomer]);
}
