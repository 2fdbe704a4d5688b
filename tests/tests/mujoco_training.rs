//! A short HalfCheetah-v5 SOAP run beats a random policy.
//!
//! 20,480 steps (20 episodes of 1000 steps) of SOAP with four options through the learner
//! binary, with the paper's rl-zoo settings for the env (`VecNormalize`, `log_std_init = -2`).
//! The baseline is measured here too: uniformly random actions in the action box, same env,
//! same number of episodes (the last five SOAP episodes against five random ones). With
//! `log_std_init = -2` the untrained policy already acts almost deterministically near zero,
//! which beats random actions by itself, so the run must also beat its own first five episodes.
//! Per-episode SOAP returns come out of `progress.csv`: below 100 episodes SB3's windowed
//! mean covers every episode, so `mean × episodes` is the running sum of returns.
#![cfg(feature = "mujoco")]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use soap_envs::{make_env, Action, Environment, Space};
use soap_tests::{scratch_dir, train};

const ENV: &str = "HalfCheetah-v5";
const EPISODES: usize = 5;

/// Mean undiscounted return of `episodes` episodes of uniformly random actions.
fn random_policy_return(episodes: usize) -> f64 {
    let mut env = make_env(ENV).expect("MuJoCo env builds (make mujoco-setup)");
    let Space::Box { low, high } = env.action_space() else {
        panic!("continuous actions")
    };
    let mut obs = vec![0.0f32; env.observation_space().raw_dim()];
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut action = vec![0.0f32; low.len()];
    let mut total = 0.0;
    for ep in 0..episodes {
        env.reset(Some(ep as u64), &mut obs);
        loop {
            for (a, (lo, hi)) in action.iter_mut().zip(low.iter().zip(&high)) {
                *a = rng.random_range(*lo..*hi);
            }
            let out = env.step(Action::Continuous(&action), &mut obs).expect("step");
            total += out.reward;
            if out.done() {
                break;
            }
        }
    }
    total / episodes as f64
}

/// Returns of the episodes finished between consecutive progress rows, recovered from the
/// windowed means (valid while fewer than 100 episodes have finished).
fn episode_returns(progress: &str) -> Vec<f64> {
    let mut returns = Vec::new();
    let (mut prev_episodes, mut prev_sum) = (0u64, 0.0f64);
    for line in progress.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        let episodes: u64 = cols[2].parse().unwrap();
        if episodes == prev_episodes {
            continue;
        }
        let sum = cols[3].parse::<f64>().unwrap() * episodes as f64;
        let finished = episodes - prev_episodes;
        for _ in 0..finished {
            returns.push((sum - prev_sum) / finished as f64);
        }
        (prev_episodes, prev_sum) = (episodes, sum);
    }
    returns
}

#[test]
fn soap_halfcheetah_beats_random_in_20k_steps() {
    let random = random_policy_return(EPISODES);
    let dir = scratch_dir("mujoco-halfcheetah");
    train(
        &dir,
        &["--env", ENV, "--algo", "soap", "--total-steps", "20480", "--seed", "1"],
    );
    let progress = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
    let returns = episode_returns(&progress);
    assert_eq!(returns.len(), 20, "20 episodes of 1000 steps");
    let mean = |r: &[f64]| r.iter().sum::<f64>() / r.len() as f64;
    let (first, last) = (mean(&returns[..EPISODES]), mean(&returns[returns.len() - EPISODES..]));
    eprintln!("random policy {random:.1}, SOAP first {first:.1} / last {last:.1}, all {returns:.0?}");
    assert!(
        last > random + 100.0,
        "SOAP {last:.1} does not beat random {random:.1} by 100"
    );
    assert!(
        last > first + 100.0,
        "SOAP did not learn: first episodes {first:.1}, last {last:.1}"
    );
}
