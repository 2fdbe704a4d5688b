//! Agent steps per second of `gym:BreakoutNoFrameskip-v4` through the bridge and the vector
//! env (one env, one thread): SB3's Atari preprocessing in Python (4 emulator frames, max-pool,
//! grayscale, resize) plus the Rust frame stack, auto-resets included (`make bench-gym`; cargo
//! feature `gym`; needs ale-py and OpenCV from `make setup`). Not a test: a measurement.
use std::time::Instant;

use soap_envs::{VecEnv, VecStep};

/// Agent steps (`SOAP_BENCH_ATARI_STEPS` overrides); each is 4 emulator frames.
const DEFAULT_STEPS: usize = 2_000;
const ID: &str = "gym:BreakoutNoFrameskip-v4";

fn main() {
    let steps = std::env::var("SOAP_BENCH_ATARI_STEPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(DEFAULT_STEPS);
    let mut venv = VecEnv::new(ID, 1, 0).unwrap_or_else(|e| panic!("{ID}: {e}"));
    let mut out = VecStep::default();
    // Breakout's 4 actions in a fixed pattern, drawn before the clock starts.
    let actions: Vec<f32> = (0..steps)
        .map(|t| (((t as u64 * 2_654_435_761) >> 7) & 3) as f32)
        .collect();
    let (mut dones, mut games) = (0, 0);
    let start = Instant::now();
    for a in &actions {
        venv.step(std::slice::from_ref(a), &mut out).expect("step");
        dones += usize::from(out.terminated[0] || out.truncated[0]);
        games += out.episodes.len();
    }
    let seconds = start.elapsed().as_secs_f64();
    println!("{ID} through VecEnv, 1 env, one thread, {steps} agent steps ({dones} dones, {games} games)");
    println!(
        "{:.0} agent steps/s ({:.0} emulator frames/s, {:.1} us per agent step)",
        steps as f64 / seconds,
        4.0 * steps as f64 / seconds,
        1e6 * seconds / steps as f64
    );
}
