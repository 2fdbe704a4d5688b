//! The paper's corridor memory task, `corridor-l{L}` (ARCHITECTURE.md, "Environments"):
//!
//! ```text
//!                                   [up]      obs(up)   = yellow if target up else grey
//!   [0] → [1] → … → [L−1] ──a=0──▶  ↗
//!                         ──a=1──▶  ↘
//!                                   [down]    obs(down) = grey if target up else yellow
//! ```
//! Reset: position 0, `target_up ~ Bernoulli(1/2)`, obs blue (target up) or red (target down).
//! Step from cell `p < L−1`: `p+1` whatever the action, reward 0. Step from `L−1`: action 0 to
//! up, 1 to down, reward 0. Step from up/down: terminated, reward +1 on the target cell, −1 on
//! the other. So every episode lasts exactly L+1 steps and there is no time limit; the only
//! information about the target is the first observation, which the agent must remember.
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::environment::{Action, Environment, StepOutcome};
use super::error::EnvError;
use super::render::{corridor_frame, Frame};
use super::space::Space;

/// Where the agent stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum CorridorCell {
    /// Cell `i` of the corridor, `0 ≤ i ≤ L−1`.
    Row(usize),
    /// The cell above the right end.
    Up,
    /// The cell below the right end.
    Down,
}

/// The corridor env; serde keeps position, target, episode state and RNG for checkpoints.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Corridor {
    length: usize,
    cell: CorridorCell,
    target_up: bool,
    needs_reset: bool,
    rng: ChaCha8Rng,
}

impl Corridor {
    /// Observation: an ordinary corridor cell.
    pub const WHITE: usize = 0;
    /// Observation: the start cell when the target is up.
    pub const BLUE: usize = 1;
    /// Observation: the start cell when the target is down.
    pub const RED: usize = 2;
    /// Observation: the rewarding (+1) end cell.
    pub const YELLOW: usize = 3;
    /// Observation: the penalising (−1) end cell.
    pub const GREY: usize = 4;
    /// Action: from the last corridor cell, go to the up cell.
    pub const UP: usize = 0;
    /// Action: from the last corridor cell, go to the down cell.
    pub const DOWN: usize = 1;
    /// Number of distinct observations (colours).
    pub const NUM_COLOURS: usize = 5;
    /// Number of actions.
    pub const NUM_ACTIONS: usize = 2;

    /// A corridor of `length` cells (L ≥ 1). Its RNG starts as if seeded with 0 so an env
    /// that is reset without a seed is still reproducible; it must be reset before stepping.
    pub fn new(length: usize) -> Result<Self, EnvError> {
        if length == 0 {
            return Err(EnvError::InvalidParameter {
                reason: "corridor length must be at least 1".to_owned(),
            });
        }
        Ok(Self {
            length,
            cell: CorridorCell::Row(0),
            target_up: true,
            needs_reset: true,
            rng: ChaCha8Rng::seed_from_u64(0),
        })
    }

    /// L, the number of corridor cells before the fork.
    pub fn length(&self) -> usize {
        self.length
    }

    /// Whether the rewarding cell of the current episode is the up cell.
    pub fn target_up(&self) -> bool {
        self.target_up
    }

    /// The agent's current cell.
    pub fn cell(&self) -> CorridorCell {
        self.cell
    }

    /// The colour the agent sees on its current cell.
    pub fn colour(&self) -> usize {
        match (self.cell, self.target_up) {
            (CorridorCell::Row(0), true) => Self::BLUE,
            (CorridorCell::Row(0), false) => Self::RED,
            (CorridorCell::Row(_), _) => Self::WHITE,
            (CorridorCell::Up, true) | (CorridorCell::Down, false) => Self::YELLOW,
            (CorridorCell::Up, false) | (CorridorCell::Down, true) => Self::GREY,
        }
    }
}

impl Environment for Corridor {
    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        Ok(Some(corridor_frame(self.length, self.cell, self.target_up)))
    }

    fn observation_space(&self) -> Space {
        Space::Discrete(Self::NUM_COLOURS)
    }

    fn action_space(&self) -> Space {
        Space::Discrete(Self::NUM_ACTIONS)
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        self.target_up = self.rng.random_bool(0.5);
        self.cell = CorridorCell::Row(0);
        self.needs_reset = false;
        obs.copy_from_slice(&[self.colour() as f32]);
    }

    fn step(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        if self.needs_reset {
            return Err(EnvError::NeedsReset);
        }
        if obs.len() != 1 {
            return Err(EnvError::BufferLength {
                what: "observation",
                expected: 1,
                got: obs.len(),
            });
        }
        let go_up = match action {
            Action::Discrete(Self::UP) => true,
            Action::Discrete(Self::DOWN) => false,
            other => {
                return Err(EnvError::InvalidAction {
                    action: format!("{other:?}"),
                    space: self.action_space(),
                })
            }
        };
        let mut outcome = StepOutcome {
            reward: 0.0,
            terminated: false,
            truncated: false,
            game: None,
        };
        match self.cell {
            CorridorCell::Row(i) if i + 1 < self.length => self.cell = CorridorCell::Row(i + 1),
            CorridorCell::Row(_) => {
                self.cell = if go_up { CorridorCell::Up } else { CorridorCell::Down };
            }
            end => {
                // The agent stays on its end cell; the terminal observation is that cell's colour.
                let on_target = (end == CorridorCell::Up) == self.target_up;
                outcome.reward = if on_target { 1.0 } else { -1.0 };
                outcome.terminated = true;
                self.needs_reset = true;
            }
        }
        obs[0] = self.colour() as f32;
        Ok(outcome)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Plays one episode with `policy(t)` and returns (observations, outcomes).
    fn play(env: &mut Corridor, seed: u64, policy: impl Fn(usize) -> usize) -> (Vec<usize>, Vec<StepOutcome>) {
        let mut obs = [0.0f32];
        env.reset(Some(seed), &mut obs);
        let mut seen = vec![obs[0] as usize];
        let mut outcomes = Vec::new();
        for t in 0..10_000 {
            let out = env.step(Action::Discrete(policy(t)), &mut obs).unwrap();
            seen.push(obs[0] as usize);
            outcomes.push(out);
            if out.done() {
                break;
            }
        }
        (seen, outcomes)
    }

    #[test]
    fn episode_lasts_l_plus_one_steps_whatever_the_actions() {
        let policies: [fn(usize) -> usize; 4] = [|_| 0, |_| 1, |t| t % 2, |t| (t * 7 + 3) % 5 % 2];
        for length in [1, 3, 20] {
            let mut env = Corridor::new(length).unwrap();
            for (seed, policy) in policies.iter().enumerate() {
                let (_, outcomes) = play(&mut env, seed as u64, policy);
                assert_eq!(outcomes.len(), length + 1, "L={length}");
                let last = outcomes.last().unwrap();
                assert!(last.terminated && !last.truncated);
                assert!(outcomes[..length].iter().all(|o| !o.done() && o.reward == 0.0));
            }
        }
    }

    #[test]
    fn right_final_action_gets_plus_one_wrong_minus_one() {
        for length in [1, 3, 20] {
            let mut env = Corridor::new(length).unwrap();
            for seed in 0..16 {
                let mut obs = [0.0f32];
                env.reset(Some(seed), &mut obs);
                let up = env.target_up();
                let right = if up { Corridor::UP } else { Corridor::DOWN };
                let (_, good) = play(&mut env, seed, |_| right);
                assert_eq!(good.last().unwrap().reward, 1.0);
                let (_, bad) = play(&mut env, seed, |_| 1 - right);
                assert_eq!(bad.last().unwrap().reward, -1.0);
                assert_eq!(env.target_up(), up, "same seed, same target");
            }
        }
    }

    #[test]
    fn observations_follow_the_colour_code() {
        for length in [1, 3, 20] {
            let mut env = Corridor::new(length).unwrap();
            for seed in 0..16 {
                for final_action in [Corridor::UP, Corridor::DOWN] {
                    let (seen, _) = play(&mut env, seed, |_| final_action);
                    let up = env.target_up();
                    assert_eq!(seen[0], if up { Corridor::BLUE } else { Corridor::RED });
                    assert!(seen[1..length].iter().all(|&c| c == Corridor::WHITE), "{seen:?}");
                    let end = match (final_action == Corridor::UP, up) {
                        (true, true) | (false, false) => Corridor::YELLOW,
                        _ => Corridor::GREY,
                    };
                    assert_eq!(seen[length], end, "L={length} seed={seed} {seen:?}");
                    assert_eq!(seen.len(), length + 2);
                }
            }
        }
    }

    #[test]
    fn target_is_up_about_half_the_time() {
        let mut env = Corridor::new(3).unwrap();
        let mut obs = [0.0f32];
        let n = 4000;
        let seeded = (0..n)
            .filter(|&s| {
                env.reset(Some(s), &mut obs);
                env.target_up()
            })
            .count();
        let continued = (0..n)
            .filter(|_| {
                env.reset(None, &mut obs);
                env.target_up()
            })
            .count();
        // Binomial(4000, 1/2) has sd ≈ 31.6: ±150 is a ~4.7 sigma band.
        for ups in [seeded, continued] {
            assert!((ups as i64 - n as i64 / 2).abs() < 150, "{ups} of {n}");
        }
    }

    #[test]
    fn stepping_after_the_end_or_with_bad_actions_is_an_error() {
        let mut env = Corridor::new(1).unwrap();
        let mut obs = [0.0f32];
        env.reset(Some(3), &mut obs);
        assert!(matches!(
            env.step(Action::Discrete(2), &mut obs),
            Err(EnvError::InvalidAction { .. })
        ));
        assert!(matches!(
            env.step(Action::Continuous(&[0.0]), &mut obs),
            Err(EnvError::InvalidAction { .. })
        ));
        assert!(matches!(
            env.step(Action::Discrete(0), &mut []),
            Err(EnvError::BufferLength { .. })
        ));
        assert_eq!(env.cell(), CorridorCell::Row(0), "errors leave the state unchanged");
        env.step(Action::Discrete(0), &mut obs).unwrap();
        assert!(env.step(Action::Discrete(0), &mut obs).unwrap().terminated);
        assert!(matches!(
            env.step(Action::Discrete(0), &mut obs),
            Err(EnvError::NeedsReset)
        ));
        assert!(Corridor::new(0).is_err());
    }
}
