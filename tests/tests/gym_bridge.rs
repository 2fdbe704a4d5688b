//! The gymnasium bridge through the binaries: `gym:CartPole-v1` trains to the same
//! bytes as the native `CartPole-v1`, LunarLander-v3 is learned past a random policy, and the
//! faults (unknown id, missing module, unsupported space, a Python exception in step or reset,
//! in-process and in an actor) end with one clear line and the right exit code.
#![cfg(feature = "gym")]

use soap_tests::cluster::{params, start_learner, status, wait_until, Proc};
use soap_tests::{bin, scratch_dir, summary, venv_python, workspace_root};
use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// `learner ARGS` with the test env module importable.
fn gym_learner(args: &[&str]) -> Output {
    Command::new(bin("learner"))
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .env("PYTHONPATH", workspace_root().join("tests").join("gym"))
        .output()
        .expect("spawn learner")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn train_into(dir: &Path, args: &[&str]) {
    let mut all = vec!["--run-dir", dir.to_str().unwrap(), "--quiet"];
    all.extend_from_slice(args);
    let out = gym_learner(&all);
    assert!(out.status.success(), "{:?} failed: {}", args, stderr(&out));
}

/// Bit patterns of every parameter, by name.
fn param_bits(dir: &Path) -> HashMap<String, Vec<u32>> {
    params(dir)
        .into_iter()
        .map(|(k, v)| (k, v.into_iter().map(f32::to_bits).collect()))
        .collect()
}

/// SOAP, seed 4, 4 envs, 3 updates of CartPole's rl-zoo settings (n_steps 32).
const CARTPOLE_ARGS: [&str; 8] = [
    "--algo",
    "soap",
    "--seed",
    "4",
    "--total-steps",
    "384",
    "--set",
    "ppo.n_envs=4",
];

#[test]
fn gym_cartpole_equals_native() {
    if venv_python("gym_cartpole_equals_native").is_none() {
        return;
    }
    let root = scratch_dir("gym-cartpole-eq");
    let run = |tag: &str, env: &str, extra: &[&str]| {
        let dir = root.join(tag);
        std::fs::create_dir_all(&dir).unwrap();
        let mut args = vec!["--env", env];
        args.extend_from_slice(&CARTPOLE_ARGS);
        args.extend_from_slice(extra);
        if extra.is_empty() {
            train_into(&dir, &args);
        } else {
            let (mut l, _) = start_learner(&dir, "127.0.0.1:0", &args);
            assert_eq!(l.wait_exit(Duration::from_secs(120)), Some(0), "{tag}: learner exit");
        }
        dir
    };
    let native = run("native", "CartPole-v1", &[]);
    let bridged = run("gym", "gym:CartPole-v1", &[]);
    assert_eq!(summary(&native)["env_steps"], 384);
    let reference = param_bits(&native);
    assert_eq!(
        param_bits(&bridged),
        reference,
        "in-process: gym:CartPole-v1 != CartPole-v1"
    );
    assert_eq!(summary(&bridged)["episodes"], summary(&native)["episodes"]);

    // Through an actor process (the learner's --local-actors, which get the env from the
    // run's config alone), against the same setup on the native env.
    let native_actor = run("native-actor", "CartPole-v1", &["--local-actors", "1"]);
    let bridged_actor = run("gym-actor", "gym:CartPole-v1", &["--local-actors", "1"]);
    assert_eq!(
        param_bits(&bridged_actor),
        param_bits(&native_actor),
        "through an actor: gym:CartPole-v1 != CartPole-v1"
    );
}

/// LunarLander-v3 with rl-zoo's settings but a small budget (16 envs × 64 steps × 40 updates):
/// PPO's final mean return must beat a uniform random policy measured on the same env.
#[test]
fn gym_lunar_lander_beats_random() {
    let Some(python) = venv_python("gym_lunar_lander_beats_random") else {
        return;
    };
    let random = Command::new(&python)
        .args([
            "-c",
            "import gymnasium as gym, numpy as np\n\
             e = gym.make('LunarLander-v3'); rets = []\n\
             for s in range(30):\n\
             \x20   e.reset(seed=s); e.action_space.seed(s); done, r = False, 0.0\n\
             \x20   while not done:\n\
             \x20       _, rew, term, trunc, _ = e.step(e.action_space.sample()); r += rew; done = term or trunc\n\
             \x20   rets.append(r)\n\
             print(np.mean(rets))",
        ])
        .output()
        .expect("random policy");
    assert!(random.status.success(), "{}", stderr(&random));
    let random: f64 = String::from_utf8_lossy(&random.stdout).trim().parse().unwrap();
    let dir = scratch_dir("gym-lunar");
    train_into(
        &dir,
        &[
            "--env",
            "gym:LunarLander-v3",
            "--algo",
            "ppo",
            "--seed",
            "1",
            "--total-steps",
            "40960",
            "--set",
            "ppo.n_steps=64",
            "--set",
            "ppo.learning_rate=1e-3",
        ],
    );
    let s = summary(&dir);
    let trained = s["final_return_mean"].as_f64().expect("episodes finished");
    assert!(
        trained > random + 50.0,
        "LunarLander: trained mean return {trained} does not beat random {random} by 50"
    );
}

/// Unknown id, a module that does not import, an unsupported space: one line naming it, exit 2,
/// before any run dir is written.
#[test]
fn gym_bad_envs_are_usage_errors() {
    if venv_python("gym_bad_envs_are_usage_errors").is_none() {
        return;
    }
    let cases: [(&[&str], &str); 3] = [
        (&["--env", "gym:NoSuchSoapEnv-v0"], "NoSuchSoapEnv"),
        (
            &["--env", "gym:CartPole-v1", "--gym-import", "no_such_soap_module"],
            "no_such_soap_module",
        ),
        (&["--env", "gym:SoapText-v0", "--gym-import", "soap_test_envs"], "Text("),
    ];
    for (args, needle) in cases {
        let dir = scratch_dir("gym-bad");
        let mut all = args.to_vec();
        all.extend_from_slice(&["--run-dir", dir.to_str().unwrap()]);
        let out = gym_learner(&all);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(needle) && err.trim_end().lines().count() == 1,
            "{args:?}: {err}"
        );
        assert!(!dir.join("checkpoint").exists());
    }
}

/// Printing a config imports nothing it names: `--print-config` of a run whose module does not
/// exist prints the config (training it is what fails, as above), and a sweep plans such a run
/// without importing it either.
#[test]
fn printing_a_gym_config_runs_none_of_its_python() {
    if venv_python("printing_a_gym_config_runs_none_of_its_python").is_none() {
        return;
    }
    let args = [
        "--env",
        "gym:CartPole-v1",
        "--gym-import",
        "no_such_soap_module",
        "--set",
        "gym.wrappers=[\"time.sleep\"]",
        "--print-config",
    ];
    let out = gym_learner(&args);
    assert!(out.status.success(), "{}", stderr(&out));
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(
        printed.contains("no_such_soap_module") && printed.contains("time.sleep"),
        "{printed}"
    );

    // A sweep plans it (not a spec error, exit 2, which importing the module would give) and
    // the run itself, the one that trains, is what fails and is reported.
    let dir = scratch_dir("gym-plan");
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        "envs = [\"gym:CartPole-v1\"]\nalgos = [\"ppo\"]\nseeds = [1]\ntotal_steps = 256\n\
         [set]\n\"gym.imports\" = [\"no_such_soap_module\"]\n",
    )
    .unwrap();
    let out = soap_tests::sweep::sweep(&spec, &dir.join("out"), &["--jobs", "1"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "planned, then the run failed: {err}");
    assert!(err.contains("failed"), "{err}");
}

/// `--env gym:SoapFault-v0` whose env first reset with seed `fail_seed` raises in step
/// `fail_at` (0: in reset), with the run's seed and env count.
fn fault_args(fail_at: u32, fail_seed: u64, seed: u64, n_envs: usize) -> Vec<String> {
    [
        "--env",
        "gym:SoapFault-v0",
        "--gym-import",
        "soap_test_envs",
        "--set",
        &format!("env.kwargs.fail_at={fail_at}"),
        "--set",
        &format!("env.kwargs.fail_seed={fail_seed}"),
        "--seed",
        &seed.to_string(),
        "--set",
        &format!("ppo.n_envs={n_envs}"),
    ]
    .map(str::to_owned)
    .to_vec()
}

/// A Python exception in `step` of env #2 (run seed 7: the env first reset with seed 9) of an
/// in-process run: exit 1, one error line naming the env, its index and the message, and a
/// checkpoint of the state reached that a resume can continue from.
#[test]
fn gym_step_exception_in_process_checkpoints_and_exits_1() {
    if venv_python("gym_step_exception_in_process").is_none() {
        return;
    }
    let dir = scratch_dir("gym-fault");
    let mut args = fault_args(150, 9, 7, 3);
    args.extend(
        [
            "--set",
            "ppo.n_steps=64",
            "--total-steps",
            "100000",
            "--run-dir",
            dir.to_str().unwrap(),
            "--quiet",
        ]
        .map(str::to_owned),
    );
    let out = gym_learner(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("gym:SoapFault-v0")
            && err.contains("#2")
            && err.contains("step")
            && err.contains("RuntimeError: soap test fault at step 150"),
        "{err}"
    );
    assert!(dir.join("checkpoint").exists(), "the state reached is saved");
    // Two updates (128 steps per env) were done before the fault at step 150.
    let resumed = gym_learner(&["--resume", dir.to_str().unwrap(), "--total-steps", "576", "--quiet"]);
    let err = stderr(&resumed);
    // The restored envs are fresh (no env fails again: the faulty one restarts with another
    // seed), so the resumed run reaches its end.
    assert!(resumed.status.success(), "resume of a gym run: {err}");
    assert_eq!(summary(&dir)["env_steps"], 576);
}

/// An exception in `reset` is reported the same way (env index, message) at the first reset.
#[test]
fn gym_reset_exception_names_env_and_message() {
    if venv_python("gym_reset_exception").is_none() {
        return;
    }
    let dir = scratch_dir("gym-reset-fault");
    let mut args = fault_args(0, 1, 0, 2);
    args.extend(["--run-dir".to_owned(), dir.to_str().unwrap().to_owned()]);
    let out = gym_learner(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let err = stderr(&out);
    assert_ne!(out.status.code(), Some(0), "{err}");
    assert!(
        err.contains("#1") && err.contains("reset") && err.contains("RuntimeError: soap test fault in reset"),
        "{err}"
    );
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}

/// Distributed: the actor whose env raises exits non-zero with the env, index and message; the
/// learner frees its slot (Status shows the actor lost, with the reason) and keeps serving.
#[test]
fn gym_actor_exception_exits_nonzero_and_status_shows_why() {
    if venv_python("gym_actor_exception").is_none() {
        return;
    }
    let dir = scratch_dir("gym-actor-fault");
    std::fs::create_dir_all(&dir).unwrap();
    let mut args = fault_args(100, 4, 3, 2);
    args.extend(
        [
            "--set",
            "ppo.n_steps=32",
            "--total-steps",
            "100000",
            "--actor-timeout",
            "30",
        ]
        .map(str::to_owned),
    );
    let (code, text, url, _learner) = fault_actor(&dir, &args, "2");
    assert!(matches!(code, Some(c) if c != 0), "actor exit {code:?}: {text}");
    assert!(
        text.contains("#1") && text.contains("RuntimeError: soap test fault at step 100"),
        "{text}"
    );
    // Well before the 30 s silence timeout: the actor said why it left.
    wait_left_reason(&url, "soap test fault at step 100");
    assert_eq!(status(&url).unwrap()["lost_actors"], 1);
}

/// A learner for `args` (the SoapFault env) and one actor stepping `envs` envs of it, run
/// until the actor exits: its exit code and log, the learner's URL and process.
fn fault_actor(dir: &Path, args: &[String], envs: &str) -> (Option<i32>, String, String, Proc) {
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    // The learner checks the env (imports soap_test_envs) before serving.
    std::env::set_var("PYTHONPATH", workspace_root().join("tests").join("gym"));
    let (learner, url) = start_learner(dir, "127.0.0.1:0", &args);
    let log = dir.with_extension("actor.log");
    let child = Command::new(bin("actor"))
        .args(["--connect", &url, "--envs", envs])
        .env("PYTHONPATH", workspace_root().join("tests").join("gym"))
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("spawn actor");
    let mut actor = Proc { child };
    let code = actor.wait_exit(Duration::from_secs(60));
    (code, std::fs::read_to_string(&log).unwrap_or_default(), url, learner)
}

/// Waits until Status shows a lost actor whose leaving reason contains `needle`.
fn wait_left_reason(url: &str, needle: &str) {
    wait_until(Duration::from_secs(10), "the actor's row to show why it left", || {
        status(url).is_some_and(|s| {
            s["actors"].as_array().is_some_and(|rows| {
                rows.iter()
                    .any(|r| r["connected"] == false && r["left_reason"].as_str().is_some_and(|m| m.contains(needle)))
            })
        })
    });
}

/// A `step` that hangs (the env sleeps for an hour at step 60) stops the run within the
/// deadline `gym.step_timeout` gives it: in-process the learner exits 3 naming the env, with the
/// checkpoint of its last rollout boundary (here the start); an
/// actor tells the learner why before it exits 3 (Status shows the reason long before its
/// 30 s silence timeout).
#[test]
fn a_hung_gym_step_stops_the_run_at_the_deadline_naming_the_env() {
    if venv_python("a_hung_gym_step").is_none() {
        return;
    }
    let hang = ["--set", "env.kwargs.hang=true", "--set", "gym.step_timeout=2"].map(str::to_owned);
    let dir = scratch_dir("gym-hang");
    let mut args = fault_args(60, 0, 0, 1);
    args.extend(hang.clone());
    args.extend(["--run-dir".to_owned(), dir.to_str().unwrap().to_owned()]);
    let started = std::time::Instant::now();
    let out = gym_learner(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(3), "{err}");
    assert!(
        started.elapsed() < Duration::from_secs(60),
        "stopped at the deadline: {err}"
    );
    assert!(
        err.contains("gym:SoapFault-v0") && err.contains("gym.step_timeout"),
        "{err}"
    );
    assert!(dir.join("checkpoint/state.json").exists(), "{err}");

    let dir = scratch_dir("gym-hang-actor");
    std::fs::create_dir_all(&dir).unwrap();
    let mut args = fault_args(60, 0, 0, 1);
    args.extend(hang);
    args.extend(["--total-steps", "100000", "--actor-timeout", "30"].map(str::to_owned));
    let (code, text, url, _learner) = fault_actor(&dir, &args, "1");
    assert_eq!(code, Some(3), "actor: {text}");
    wait_left_reason(&url, "gym.step_timeout");
}

/// SIGTERM while a Python `step` hangs in an in-process run (the env sleeps for an hour at its
/// step 300, `gym.step_timeout` is 10 minutes): the learner does not wait for the call. Within
/// seconds it writes the checkpoint of the last rollout boundary (update 4 of 64-step rollouts)
/// and exits 143, naming the call, and `--resume` continues from that checkpoint.
#[test]
fn sigterm_during_a_hung_gym_step_checkpoints_the_last_boundary() {
    if venv_python("sigterm_during_a_hung_gym_step").is_none() {
        return;
    }
    let dir = scratch_dir("gym-hang-term");
    let mut args = fault_args(300, 0, 0, 1);
    args.extend(
        [
            "--set",
            "env.kwargs.hang=true",
            "--set",
            "gym.step_timeout=600",
            "--set",
            "ppo.n_steps=64",
            "--set",
            "ppo.batch_size=32",
            "--total-steps",
            "10000",
            "--quiet",
            "--run-dir",
            dir.to_str().unwrap(),
        ]
        .map(str::to_owned),
    );
    let log = dir.with_extension("log");
    let child = Command::new(bin("learner"))
        .args(&args)
        .env("RAYON_NUM_THREADS", "1")
        .env("PYTHONPATH", workspace_root().join("tests").join("gym"))
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("spawn learner");
    let mut learner = Proc { child };
    let rows = || {
        std::fs::read_to_string(dir.join("progress.csv"))
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0)
    };
    wait_until(Duration::from_secs(60), "4 updates before the hang", || rows() >= 4);
    std::thread::sleep(Duration::from_secs(1)); // steps 257-300 take milliseconds
    learner.signal("TERM");
    let signalled = std::time::Instant::now();
    let code = learner.wait_exit(Duration::from_secs(20));
    let err = std::fs::read_to_string(&log).unwrap_or_default();
    assert_eq!(code, Some(143), "{err}");
    assert!(
        signalled.elapsed() < Duration::from_secs(10),
        "stopped within seconds: {err}"
    );
    assert!(
        err.contains("SIGTERM") && err.contains("gym:SoapFault-v0") && err.contains("update 4"),
        "{err}"
    );
    assert_eq!(rows(), 4, "no row past the boundary");
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("checkpoint/state.json")).unwrap()).unwrap();
    assert_eq!(state["updates"], 4, "the checkpoint is the last rollout boundary");
    // 256 more steps end before the env's step 300.
    let out = gym_learner(&["--resume", dir.to_str().unwrap(), "--total-steps", "512", "--quiet"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(summary(&dir)["updates"], 8);
}

/// An env that returns a NaN observation (env #1 at its step 40) is named where it happens: the
/// in-process run stops with one line naming the env, its index, the step and the value (exit 1,
/// with a checkpoint), instead of training on it until the loss diverges.
#[test]
fn a_non_finite_env_output_is_named_where_it_happens() {
    if venv_python("a_non_finite_env_output").is_none() {
        return;
    }
    let dir = scratch_dir("gym-nan");
    let mut args = fault_args(40, 1, 0, 2);
    args.extend(["--set", "env.kwargs.nan=true", "--run-dir", dir.to_str().unwrap()].map(str::to_owned));
    let out = gym_learner(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("gym:SoapFault-v0")
            && err.contains("#1")
            && err.contains("observation[1] = NaN")
            && err.contains("step 40"),
        "{err}"
    );
    assert!(
        dir.join("checkpoint/state.json").exists(),
        "the state reached is checkpointed"
    );
}
