//! gymnasium 1.x `CartPole-v1` (classic control, Barto, Sutton & Anderson 1983), Euler
//! integrator with τ = 0.02, in f64 with gymnasium's exact order of operations:
//!
//! ```text
//! F     = +10 if a = 1 else −10
//! temp  = (F + m_p·l·θ̇²·sin θ) / (m_c + m_p)
//! θ̈     = (g·sin θ − cos θ·temp) / (l·(4/3 − m_p·cos²θ / (m_c + m_p)))
//! ẍ     = temp − m_p·l·θ̈·cos θ / (m_c + m_p)
//! x ← x + τ·ẋ,   ẋ ← ẋ + τ·ẍ,   θ ← θ + τ·θ̇,   θ̇ ← θ̇ + τ·θ̈
//! ```
//! with g = 9.8, m_c = 1, m_p = 0.1, l = 0.5 (half pole length). The observation is the state
//! cast to f32. Terminated when |x| > 2.4 or |θ| > 12°; reward 1.0 on every step including the
//! terminating one; the `TimeLimit` wrapper of `gym.make` truncates at 500 steps. Reset draws
//! the four state variables from U(−0.05, 0.05) with numpy's `PCG64(SeedSequence(seed))`, the
//! generator gymnasium's `reset(seed=…)` builds ([`NumpyPcg64`]), so the same seeds give
//! gymnasium's own start states and the bridged `gym:CartPole-v1` runs the same episodes.
//!
//! After termination gymnasium keeps stepping with reward 0 and a warning
//! (`steps_beyond_terminated`); that is undefined behaviour there, and an error
//! ([`EnvError::NeedsReset`]) here, as it is behind gymnasium's `OrderEnforcing` for truncation.
use serde::{Deserialize, Serialize};

use super::environment::{Action, Environment, StepOutcome};
use super::error::EnvError;
use super::exact_float;
use super::numpy_random::NumpyPcg64;
use super::render::{cartpole_frame, Frame};
use super::space::Space;

/// Gravity g (m/s²).
const GRAVITY: f64 = 9.8;
/// Cart mass m_c (kg).
const MASSCART: f64 = 1.0;
/// Pole mass m_p (kg).
const MASSPOLE: f64 = 0.1;
/// m_c + m_p, computed as gymnasium does (`masspole + masscart`).
const TOTAL_MASS: f64 = MASSPOLE + MASSCART;
/// Half the pole's length l (m).
const LENGTH: f64 = 0.5;
/// m_p·l.
const POLEMASS_LENGTH: f64 = MASSPOLE * LENGTH;
/// |F| (N).
const FORCE_MAG: f64 = 10.0;
/// Seconds between state updates τ.
const TAU: f64 = 0.02;
/// |θ| beyond which the episode terminates: 12° as `12 * 2 * π / 360`.
const THETA_THRESHOLD_RADIANS: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;
/// |x| beyond which the episode terminates (m).
const X_THRESHOLD: f64 = 2.4;
/// Half-width of the uniform reset distribution of every state variable.
const RESET_BOUND: f64 = 0.05;
/// `max_episode_steps` of the `CartPole-v1` registration.
pub const CARTPOLE_MAX_EPISODE_STEPS: u32 = 500;

/// The cart-pole env plus its `TimeLimit` counter; serde keeps the f64 state bit-exact.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CartPole {
    /// (x, ẋ, θ, θ̇) in f64, as gymnasium's `env.unwrapped.state`.
    #[serde(with = "exact_float::f64_array")]
    state: [f64; 4],
    /// Steps taken in the current episode (gymnasium's `TimeLimit._elapsed_steps`).
    elapsed_steps: u32,
    /// Whether the last step ended the episode (or no reset happened yet).
    needs_reset: bool,
    rng: NumpyPcg64,
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new()
    }
}

impl CartPole {
    /// A cart-pole whose RNG starts as if seeded with 0 (so unseeded resets are reproducible);
    /// it must be reset before stepping.
    pub fn new() -> Self {
        Self {
            state: [0.0; 4],
            elapsed_steps: 0,
            needs_reset: true,
            rng: NumpyPcg64::from_seed(0),
        }
    }

    /// The f64 state (x, ẋ, θ, θ̇), for parity checks against gymnasium's `unwrapped.state`.
    pub fn state(&self) -> [f64; 4] {
        self.state
    }

    /// Puts the system in `state` and makes it steppable (like assigning gymnasium's
    /// `env.unwrapped.state`), so trajectories can be replayed from gymnasium's own resets.
    /// The time-limit counter is left alone: see [`CartPole::set_elapsed_steps`].
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = state;
        self.needs_reset = false;
    }

    /// Steps taken in the current episode; `CARTPOLE_MAX_EPISODE_STEPS` of them truncate it.
    pub fn elapsed_steps(&self) -> u32 {
        self.elapsed_steps
    }

    /// Sets the time-limit counter (gymnasium's `TimeLimit._elapsed_steps`), for replaying a
    /// trajectory from its middle.
    pub fn set_elapsed_steps(&mut self, steps: u32) {
        self.elapsed_steps = steps;
    }

    /// Writes the observation: the f64 state narrowed to f32 (`np.array(state, float32)`).
    fn write_obs(&self, obs: &mut [f32]) {
        let narrowed = self.state.map(|v| v as f32);
        obs.copy_from_slice(&narrowed);
    }

    /// One Euler step of the dynamics, operation for operation as gymnasium writes it
    /// (Rust never fuses `a*b + c`, so every intermediate rounds like numpy's float64).
    fn integrate(&mut self, push_right: bool) {
        let [x, x_dot, theta, theta_dot] = self.state;
        let force = if push_right { FORCE_MAG } else { -FORCE_MAG };
        let costheta = theta.cos();
        let sintheta = theta.sin();
        let temp = (force + POLEMASS_LENGTH * (theta_dot * theta_dot) * sintheta) / TOTAL_MASS;
        let thetaacc = (GRAVITY * sintheta - costheta * temp)
            / (LENGTH * (4.0 / 3.0 - MASSPOLE * (costheta * costheta) / TOTAL_MASS));
        let xacc = temp - POLEMASS_LENGTH * thetaacc * costheta / TOTAL_MASS;
        self.state = [
            x + TAU * x_dot,
            x_dot + TAU * xacc,
            theta + TAU * theta_dot,
            theta_dot + TAU * thetaacc,
        ];
    }
}

impl Environment for CartPole {
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        Ok(Some(cartpole_frame(self.state[0], self.state[2])))
    }

    fn observation_space(&self) -> Space {
        let high = [
            (X_THRESHOLD * 2.0) as f32,
            f32::INFINITY,
            (THETA_THRESHOLD_RADIANS * 2.0) as f32,
            f32::INFINITY,
        ];
        Space::Box {
            low: high.iter().map(|h| -h).collect(),
            high: high.to_vec(),
        }
    }

    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        if let Some(seed) = seed {
            self.rng = NumpyPcg64::from_seed(seed);
        }
        // `np_random.uniform(low=-0.05, high=0.05, size=(4,))`, in component order.
        for v in &mut self.state {
            *v = self.rng.uniform(-RESET_BOUND, RESET_BOUND);
        }
        self.elapsed_steps = 0;
        self.needs_reset = false;
        self.write_obs(obs);
    }

    fn step(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        if self.needs_reset {
            return Err(EnvError::NeedsReset);
        }
        if obs.len() != 4 {
            return Err(EnvError::BufferLength {
                what: "observation",
                expected: 4,
                got: obs.len(),
            });
        }
        let push_right = match action {
            Action::Discrete(0) => false,
            Action::Discrete(1) => true,
            other => {
                return Err(EnvError::InvalidAction {
                    action: format!("{other:?}"),
                    space: self.action_space(),
                })
            }
        };
        self.integrate(push_right);
        let [x, _, theta, _] = self.state;
        // gymnasium's `x < -t or x > t`, which |x| > t equals for every float (a NaN state does
        // not terminate in either).
        let terminated = x.abs() > X_THRESHOLD || theta.abs() > THETA_THRESHOLD_RADIANS;
        self.elapsed_steps = self.elapsed_steps.saturating_add(1);
        let truncated = self.elapsed_steps >= CARTPOLE_MAX_EPISODE_STEPS;
        self.needs_reset = terminated || truncated;
        self.write_obs(obs);
        Ok(StepOutcome {
            reward: 1.0,
            terminated,
            truncated,
            game: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reset_is_uniform_in_the_small_box_and_seeded() {
        let mut env = CartPole::new();
        let mut a = [0.0f32; 4];
        let mut b = [0.0f32; 4];
        let mut sum = [0.0f64; 4];
        let n = 2000;
        for seed in 0..n {
            env.reset(Some(seed), &mut a);
            assert!(env.state().iter().all(|v| (-0.05..0.05).contains(v)));
            assert_eq!(a, env.state().map(|v| v as f32));
            for (s, v) in sum.iter_mut().zip(env.state()) {
                *s += v;
            }
            env.reset(Some(seed), &mut b);
            assert_eq!(a, b, "same seed, same start");
        }
        // Mean of U(−0.05, 0.05) is 0 with sd 0.0289/√2000 ≈ 6.5e−4 per component.
        assert!(sum.iter().all(|s| (s / n as f64).abs() < 3e-3), "{sum:?}");
        let first = a;
        env.reset(None, &mut b);
        assert_ne!(first, b, "an unseeded reset continues the RNG");
    }

    #[test]
    fn hand_computed_first_step_from_rest() {
        // From the upright rest state, pushing right: sinθ = 0, cosθ = 1, so
        // temp = 10/1.1, θ̈ = −temp / (0.5·(4/3 − 0.1/1.1)), ẍ = temp − 0.05·θ̈/1.1;
        // only the velocities change in the first Euler step.
        let mut env = CartPole::new();
        env.set_state([0.0; 4]);
        env.set_elapsed_steps(0);
        let mut obs = [0.0f32; 4];
        let out = env.step(Action::Discrete(1), &mut obs).unwrap();
        let temp = 10.0 / 1.1;
        let thetaacc = -temp / (0.5 * (4.0 / 3.0 - 0.1 / 1.1));
        let xacc = temp - 0.05 * thetaacc / 1.1;
        let s = env.state();
        assert_eq!((s[0], s[2]), (0.0, 0.0));
        assert!(
            (s[1] - 0.02 * xacc).abs() < 1e-15 && (s[3] - 0.02 * thetaacc).abs() < 1e-15,
            "{s:?}"
        );
        assert!(s[1] > 0.0 && s[3] < 0.0, "cart right, pole falls left");
        assert_eq!(
            out,
            StepOutcome {
                reward: 1.0,
                terminated: false,
                truncated: false,
                game: None,
            }
        );
    }

    #[test]
    fn thresholds_terminate_and_the_time_limit_truncates() {
        let mut env = CartPole::new();
        let mut obs = [0.0f32; 4];
        // Just inside |x| = 2.4, moving out: the step crosses the edge.
        env.set_state([2.399, 1.0, 0.0, 0.0]);
        env.set_elapsed_steps(0);
        let out = env.step(Action::Discrete(1), &mut obs).unwrap();
        assert!(out.terminated && !out.truncated && out.reward == 1.0);
        assert!(matches!(
            env.step(Action::Discrete(1), &mut obs),
            Err(EnvError::NeedsReset)
        ));
        // Pole past 12° to the left.
        env.set_state([0.0, 0.0, -0.2094, -1.0]);
        assert!(env.step(Action::Discrete(0), &mut obs).unwrap().terminated);
        // Step 500 of a calm episode is truncated, not terminated.
        env.set_state([0.0; 4]);
        env.set_elapsed_steps(CARTPOLE_MAX_EPISODE_STEPS - 1);
        let out = env.step(Action::Discrete(0), &mut obs).unwrap();
        assert!(out.truncated && !out.terminated);
        assert!(matches!(
            env.step(Action::Discrete(0), &mut obs),
            Err(EnvError::NeedsReset)
        ));
    }

    #[test]
    fn spaces_and_bad_actions() {
        let mut env = CartPole::new();
        let Space::Box { low, high } = env.observation_space() else {
            panic!("box")
        };
        assert_eq!(high, vec![4.8, f32::INFINITY, 0.41887903, f32::INFINITY]);
        assert_eq!(low, high.iter().map(|h| -h).collect::<Vec<_>>());
        let mut obs = [0.0f32; 4];
        env.reset(Some(0), &mut obs);
        let before = env.state();
        for bad in [Action::Discrete(2), Action::Continuous(&[1.0])] {
            assert!(matches!(env.step(bad, &mut obs), Err(EnvError::InvalidAction { .. })));
        }
        assert!(matches!(
            env.step(Action::Discrete(0), &mut obs[..3]),
            Err(EnvError::BufferLength { .. })
        ));
        assert_eq!(env.state(), before, "errors leave the state unchanged");
    }
}
