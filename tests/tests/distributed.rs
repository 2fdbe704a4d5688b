//! Distributed training through real processes on 127.0.0.1 (docs/testing.md; ARCHITECTURE.md, "Sync and async modes"):
//! synchronous runs equal in-process training, and corridor-l10 is learned over each transport.
use soap_tests::cluster::{max_param_diff, params, start_actor, start_learner, status, wait_finished, wait_until};
use soap_tests::{learner, scratch_dir, summary};
use std::time::Duration;

/// In-process training of `args` into `dir`.
fn local(dir: &std::path::Path, args: &[&str]) {
    let mut all = vec!["--run-dir", dir.to_str().unwrap(), "--quiet"];
    all.extend_from_slice(args);
    let out = learner(&all);
    assert!(
        out.status.success(),
        "in-process run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A learner in sync mode with one actor over shared memory and one over gRPC ends with the
/// parameters of in-process training with the same seed and env count, and so does
/// `--local-actors`. Corridor (SOAP, 2 envs), CartPole (SOAP, 4 envs, 2 per actor, the gRPC
/// actor's in two lanes), corridor
/// with PPOC and with DAC, and with PPO-LSTM (2 envs: each actor carries its env's sampled option
/// or LSTM state and ships what the learner needs as `state0`, docs/comparison-algorithms.md, "PPOC and DAC",
/// "PPO-LSTM").
#[test]
fn sync_distributed_equals_local() {
    let cases: [(&str, &[&str], &str); 5] = [
        (
            "corridor",
            &[
                "--env",
                "corridor-l10",
                "--algo",
                "soap",
                "--seed",
                "3",
                "--total-steps",
                "6000",
                "--set",
                "ppo.n_envs=2",
            ],
            "1",
        ),
        (
            "cartpole",
            &[
                "--env",
                "CartPole-v1",
                "--algo",
                "soap",
                "--seed",
                "2",
                "--total-steps",
                "4096",
                "--set",
                "ppo.n_envs=4",
                "--set",
                "ppo.n_steps=128",
            ],
            "2",
        ),
        // PPOC and DAC (docs/comparison-algorithms.md, "PPOC and DAC"): the sampled option is acting state the actors
        // carry across chunks; DAC also ships it in state0. Episodes of 11 steps straddle chunks.
        (
            "corridor-ppoc",
            &[
                "--env",
                "corridor-l10",
                "--algo",
                "ppoc",
                "--seed",
                "4",
                "--total-steps",
                "3072",
                "--set",
                "ppo.n_envs=2",
            ],
            "1",
        ),
        (
            "corridor-dac",
            &[
                "--env",
                "corridor-l10",
                "--algo",
                "dac",
                "--seed",
                "5",
                "--total-steps",
                "3072",
                "--set",
                "ppo.n_envs=2",
            ],
            "1",
        ),
        (
            "corridor-lstm",
            &[
                "--env",
                "corridor-l10",
                "--algo",
                "ppo-lstm",
                "--seed",
                "3",
                "--total-steps",
                "2048",
                "--set",
                "ppo.n_envs=2",
            ],
            "1",
        ),
    ];
    for (tag, args, per_actor) in cases {
        let root = scratch_dir(&format!("sync-eq-{tag}"));
        let local_dir = root.join("local");
        local(&local_dir, args);
        let reference = params(&local_dir);

        let dist = root.join("distributed");
        std::fs::create_dir_all(&dist).unwrap();
        let (mut l, url) = start_learner(&dist, "127.0.0.1:0", args);
        let _shm = start_actor(&url, &["--envs", per_actor, "--transport", "shm"]);
        // Its envs in a lane each (one lane for one env): the chunks are the same.
        let lanes = ["--envs", per_actor, "--transport", "grpc", "--acting-lanes", per_actor];
        let _grpc = start_actor(&url, &lanes);
        wait_finished(&mut l, Duration::from_secs(240), &dist);
        let diff = max_param_diff(&reference, &params(&dist));
        assert!(diff <= 1e-5, "{tag}: shm+grpc actors differ from in-process by {diff}");
        assert_eq!(summary(&dist)["env_steps"], summary(&local_dir)["env_steps"]);

        let spawned = root.join("local-actors");
        std::fs::create_dir_all(&spawned).unwrap();
        let mut with_local = args.to_vec();
        with_local.extend_from_slice(&["--local-actors", "2"]);
        let (mut l, _) = start_learner(&spawned, "127.0.0.1:0", &with_local);
        wait_finished(&mut l, Duration::from_secs(240), &spawned);
        let diff = max_param_diff(&reference, &params(&spawned));
        assert!(diff <= 1e-5, "{tag}: --local-actors differs from in-process by {diff}");
    }
}

/// SOAP learns corridor-l10 in the paper's 40k steps through a learner and two actor
/// processes, over each transport.
#[test]
fn corridor_l10_learned_over_each_transport() {
    for transport in ["shm", "grpc"] {
        let dir = scratch_dir(&format!("learn-{transport}"));
        let args = [
            "--env",
            "corridor-l10",
            "--algo",
            "soap",
            "--seed",
            "1",
            "--set",
            "ppo.n_envs=2",
        ];
        let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
        let _a = start_actor(&url, &["--envs", "1", "--transport", transport]);
        let _b = start_actor(&url, &["--envs", "1", "--transport", transport]);
        // The status CLI lists both actors, connected, with the transport they use.
        wait_until(Duration::from_secs(60), "two actors in status", || {
            status(&url).is_some_and(|s| {
                let rows = s["actors"].as_array().unwrap();
                rows.len() == 2
                    && rows
                        .iter()
                        .all(|a| a["connected"] == true && a["transport"] == transport)
            })
        });
        wait_finished(&mut l, Duration::from_secs(300), &dir);
        let s = summary(&dir);
        let ret = s["final_return_mean"].as_f64().expect("episodes finished");
        assert!(s["env_steps"].as_u64().unwrap() >= 40_000, "{transport}: {s}");
        assert!(ret >= 0.9, "{transport}: final_return_mean {ret} < 0.9");
    }
}

/// With `ppo.normalize` (the MuJoCo settings) the learner owns the statistics: actors report
/// the moments of what they saw, the learner merges them and broadcasts them with the weights.
/// The merged statistics count exactly the observations the run made (steps plus first
/// resets) and are checkpointed. They are not bit-equal to in-process training: there one
/// VecNormalize updates with all envs every step, here each actor normalises with the run's
/// statistics of the last version plus its own data since, so trajectories (Hopper resets on
/// falls) drift apart; the moments must still agree loosely.
#[cfg(feature = "mujoco")]
#[test]
fn distributed_normalisation_is_merged_from_actor_reports() {
    use serde_json::Value;
    let bits = |v: &Value| f64::from_bits(v.as_u64().expect("f64 bit pattern"));
    let root = scratch_dir("dist-norm");
    let args = [
        "--env",
        "Hopper-v5",
        "--algo",
        "soap",
        "--seed",
        "4",
        "--total-steps",
        "4096",
        "--set",
        "ppo.n_envs=2",
        "--set",
        "ppo.n_steps=512",
    ];
    let local_dir = root.join("local");
    local(&local_dir, &args);
    let dist = root.join("distributed");
    std::fs::create_dir_all(&dist).unwrap();
    let mut with_actors = args.to_vec();
    with_actors.extend_from_slice(&["--local-actors", "2"]);
    let (mut l, _) = start_learner(&dist, "127.0.0.1:0", &with_actors);
    wait_finished(&mut l, Duration::from_secs(240), &dist);
    let state = |d: &std::path::Path| -> Value {
        serde_json::from_slice(&std::fs::read(d.join("checkpoint/state.json")).unwrap()).unwrap()
    };
    let local_obs = state(&local_dir)["source"]["in_process"]["collector"]["normalizer"]["obs_rms"].clone();
    let dist_obs = state(&dist)["source"]["actors"]["normalizer"]["obs"].clone();
    // 4096 steps + 2 first resets, on top of SB3's initial count of 1e-4.
    assert_eq!(bits(&dist_obs["count"]), bits(&local_obs["count"]));
    assert!((bits(&dist_obs["count"]) - 4098.0).abs() < 1e-3);
    let (mean_l, mean_d) = (
        local_obs["mean"].as_array().unwrap(),
        dist_obs["mean"].as_array().unwrap(),
    );
    let (var_l, var_d) = (
        local_obs["var"].as_array().unwrap(),
        dist_obs["var"].as_array().unwrap(),
    );
    assert_eq!(mean_d.len(), 11);
    for i in 0..11 {
        let (ml, md, vl, vd) = (bits(&mean_l[i]), bits(&mean_d[i]), bits(&var_l[i]), bits(&var_d[i]));
        assert!((ml - md).abs() < 0.25, "obs {i}: mean {md} vs in-process {ml}");
        assert!(
            vd > 0.0 && vd.is_finite() && (vd / vl) < 10.0 && (vl / vd) < 10.0,
            "obs {i}: var {vd} vs in-process {vl}"
        );
    }
}
