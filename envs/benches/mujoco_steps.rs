//! Env steps per second of every MuJoCo env, Rust vs gymnasium's own `env.step` loop, in one
//! run (`make bench-mujoco`). Not a test: a measurement.
//!
//! Both sides step one env single-threaded with uniformly random actions drawn before the
//! clock starts and reset inside the timed loop whenever an episode ends. gymnasium runs
//! through `tests/gym/mujoco_bench.py` with the venv's Python (`SOAP_GYM_PYTHON` overrides
//! `<workspace>/.build/venv/bin/python`); without it only the Rust column is printed.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use soap_envs::mujoco::MujocoTask;
use soap_envs::{make_env, Action, Environment, Space};

/// Steps per env and side (`SOAP_BENCH_STEPS` overrides).
const DEFAULT_STEPS: usize = 20_000;

/// Steps/s of our env over `steps` random actions.
fn rust_rate(id: &str, steps: usize) -> f64 {
    let mut env = make_env(id).expect("MuJoCo env builds (make mujoco-setup)");
    let Space::Box { low, high } = env.action_space() else {
        unreachable!("MuJoCo actions are boxes")
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let actions: Vec<f32> = (0..steps * low.len())
        .map(|k| rng.random_range(low[k % low.len()]..high[k % low.len()]))
        .collect();
    let mut obs = vec![0.0f32; env.observation_space().raw_dim()];
    env.reset(Some(0), &mut obs);
    let start = Instant::now();
    for action in actions.chunks_exact(low.len()) {
        let out = env.step(Action::Continuous(action), &mut obs).expect("step");
        if out.done() {
            env.reset(None, &mut obs);
        }
    }
    steps as f64 / start.elapsed().as_secs_f64()
}

/// gymnasium's steps/s per env id, or None when its Python is unavailable.
fn gymnasium_rates(ids: &[&str], steps: usize) -> Option<Vec<f64>> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = std::env::var_os("SOAP_GYM_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join(".build/venv/bin/python"));
    let out = Command::new(python)
        .arg(root.join("tests/gym/mujoco_bench.py"))
        .arg(steps.to_string())
        .args(ids)
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("gymnasium bench failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    let rates = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|line| {
            let v: serde_json::Value = serde_json::from_str(line).ok()?;
            Some(v["steps"].as_f64()? / v["seconds"].as_f64()?)
        })
        .collect::<Option<Vec<f64>>>()?;
    (rates.len() == ids.len()).then_some(rates)
}

fn main() {
    let steps = std::env::var("SOAP_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(DEFAULT_STEPS);
    let ids: Vec<&str> = MujocoTask::ALL.iter().map(|t| t.id()).collect();
    let rust: Vec<f64> = ids.iter().map(|id| rust_rate(id, steps)).collect();
    let gym = gymnasium_rates(&ids, steps);
    println!("env steps/s, one thread, {steps} random-action steps per env");
    println!("{:<16} {:>12} {:>12} {:>8}", "env", "rust", "gymnasium", "ratio");
    for (i, id) in ids.iter().enumerate() {
        match &gym {
            Some(g) => println!("{id:<16} {:>12.0} {:>12.0} {:>7.1}x", rust[i], g[i], rust[i] / g[i]),
            None => println!("{id:<16} {:>12.0} {:>12} {:>8}", rust[i], "-", "-"),
        }
    }
}
