//! Env steps per second of `gym:CartPole-v1` through the bridge, against a plain Python loop
//! over the same gymnasium env and against the native `CartPole-v1`, in one run
//! (`make bench-gym`; cargo feature `gym`). Not a test: a measurement.
//!
//! Every side steps one env single-threaded with the same 0/1 action pattern (drawn before
//! the clock starts) and resets inside the timed loop when an episode ends. The Python loop is
//! `tests/gym/gym_bench.py` run by the venv's interpreter (`SOAP_GYM_PYTHON` overrides
//! `<workspace>/.build/venv/bin/python`), the same CPython build the bridge embeds. The
//! bridge's overhead is its extra time per step over Python's own step, as a share of it.
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use soap_envs::{make_env, Action, Environment};

/// Steps per side (`SOAP_BENCH_STEPS` overrides).
const DEFAULT_STEPS: usize = 100_000;
const ID: &str = "CartPole-v1";

/// The action pattern both sides use: bit 7 of t·2654435761.
fn action(t: usize) -> usize {
    ((t as u64 * 2_654_435_761) >> 7) as usize & 1
}

/// Steps/s of `make_env(id)` through the `Environment` trait.
fn rate(id: &str, steps: usize) -> f64 {
    let mut env = make_env(id).unwrap_or_else(|e| panic!("{id}: {e}"));
    let mut obs = vec![0.0f32; env.observation_space().raw_dim()];
    env.reset(Some(0), &mut obs);
    let start = Instant::now();
    for t in 0..steps {
        let out = env.step(Action::Discrete(action(t)), &mut obs).expect("step");
        if out.done() {
            env.reset(None, &mut obs);
        }
    }
    steps as f64 / start.elapsed().as_secs_f64()
}

/// The plain Python loop's steps/s, or None when the venv's Python is unavailable.
fn python_rate(steps: usize) -> Option<f64> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = std::env::var_os("SOAP_GYM_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join(".build/venv/bin/python"));
    let out = Command::new(python)
        .arg(root.join("tests/gym/gym_bench.py"))
        .args([steps.to_string().as_str(), ID])
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("python loop failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    Some(v["steps"].as_f64()? / v["seconds"].as_f64()?)
}

fn main() {
    let steps = std::env::var("SOAP_BENCH_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(DEFAULT_STEPS);
    // Warm the interpreter (start, imports) outside the timed loops.
    rate(&format!("gym:{ID}"), 1_000);
    let native = rate(ID, steps);
    let bridge = rate(&format!("gym:{ID}"), steps);
    let python = python_rate(steps);
    println!("{ID} env steps/s, one thread, {steps} steps per side");
    println!("{:<28} {:>12} {:>12}", "side", "steps/s", "us/step");
    let row = |name: &str, r: f64| println!("{name:<28} {r:>12.0} {:>12.2}", 1e6 / r);
    row("native (Rust)", native);
    row("bridge (gym:, pyo3)", bridge);
    match python {
        Some(p) => {
            row("plain Python loop", p);
            let overhead = (1.0 / bridge - 1.0 / p) / (1.0 / p);
            println!("bridge overhead over Python's own step: {:+.1}%", 100.0 * overhead);
        }
        None => println!("plain Python loop: unavailable (make setup)"),
    }
}
