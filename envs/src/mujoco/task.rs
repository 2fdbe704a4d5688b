//! What differs between the gymnasium v5 MuJoCo envs, as one trait: model file, frame skip,
//! reset noise, observation layout and reward/termination, plus the helpers they share.
//!
//! Every env computes, after `do_simulation`, `v = (p_after − p_before) / dt` for its tracked
//! position `p` (root x, or the torso / centre-of-mass xy) and then
//! `reward = (forward + healthy) − (ctrl_cost + contact_cost)` with the terms it has; the
//! float widths follow numpy: a cost of the float32 action is float32 (`w_f32 · Σ a²` in
//! f32, numpy's pairwise order) and only widens to f64 when it meets the float64 terms.
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::numpy_sum::numpy_sum_of_squares;
use super::simulation::Simulation;

/// gymnasium's `info` reward components of one step (zero where an env has no such term);
/// kept by the env for logging.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RewardInfo {
    /// `x_velocity`: forward speed of the tracked position.
    pub x_velocity: f64,
    /// `reward_forward`: forward weight × x velocity.
    pub reward_forward: f64,
    /// `reward_ctrl`: minus the control cost.
    pub reward_ctrl: f64,
    /// `reward_contact`: minus the contact cost (Ant, Humanoid).
    pub reward_contact: f64,
    /// `reward_survive`: the healthy reward (Hopper, Walker2d, Ant, Humanoid).
    pub reward_survive: f64,
    /// `reward_dist`: minus the fingertip-target distance (Reacher).
    pub reward_dist: f64,
}

/// The result of evaluating one step: total reward, termination and its components.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Evaluation {
    /// The step's reward, in f64 as gymnasium returns it.
    pub reward: f64,
    /// `not is_healthy` for the envs that terminate when unhealthy; false otherwise.
    pub terminated: bool,
    /// The components, as gymnasium's `info`.
    pub info: RewardInfo,
}

/// The constants of one env: gymnasium's registration and constructor defaults.
#[derive(Clone, Copy, Debug)]
pub struct TaskSpec {
    /// MJCF file in gymnasium's assets directory.
    pub xml_file: &'static str,
    /// Physics steps per env step.
    pub frame_skip: usize,
    /// `max_episode_steps` of the gymnasium registration (the `TimeLimit`).
    pub max_episode_steps: u32,
}

/// One gymnasium v5 env's specifics (with its default constructor arguments).
pub trait Task: Sync {
    /// File, frame skip and time limit.
    fn spec(&self) -> TaskSpec;
    /// Checks the model has what the task reads (named bodies); a message if not.
    fn check(&self, _sim: &Simulation) -> Result<(), String> {
        Ok(())
    }
    /// Observation length for this model.
    fn obs_dim(&self, sim: &Simulation) -> usize;
    /// `reset_model`'s noisy initial (qpos, qvel), drawn from `rng`.
    fn initial_state(&self, sim: &Simulation, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>);
    /// The position whose change over a step is the velocity the forward reward pays for;
    /// read before and after `do_simulation`. Default: the root's first two coordinates
    /// (x and z for the planar envs, x and y for Swimmer); only ẋ enters the rewards.
    fn position(&self, sim: &Simulation) -> [f64; 2] {
        let qpos = sim.data().qpos();
        [qpos[0], qpos[1]]
    }
    /// `_get_obs`, each float64 narrowed to f32 into `obs` (obs_dim long).
    fn observe(&self, sim: &Simulation, obs: &mut [f32]);
    /// `_get_rew` and the termination rule, after the step. `velocity` is `(Δx, Δy) / dt`.
    fn evaluate(&self, sim: &Simulation, action: &[f32], velocity: [f64; 2]) -> Evaluation;
}

/// The most common `reset_model`: `qpos0 + U(−s, s)` and `qvel = U(−s, s)`.
pub fn uniform_reset(sim: &Simulation, scale: f64, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
    let qpos = uniform_noise(&sim.init_qpos(), scale, rng);
    let qvel = uniform_noise(&vec![0.0; sim.nv()], scale, rng);
    (qpos, qvel)
}

/// HalfCheetah's and Ant's `reset_model`: `qpos0 + U(−s, s)` and `qvel = s · N(0, 1)`.
pub fn normal_velocity_reset(sim: &Simulation, scale: f64, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
    let qpos = uniform_noise(&sim.init_qpos(), scale, rng);
    let qvel = normal_noise(&vec![0.0; sim.nv()], scale, rng);
    (qpos, qvel)
}

/// `lo < x < hi` as Python chains it (false for NaN): gymnasium's health ranges.
pub fn open_interval((lo, hi): (f64, f64), x: f64) -> bool {
    lo < x && x < hi
}

/// `init + U(−scale, scale)` per component (`np_random.uniform(-s, s, size)`).
pub fn uniform_noise(init: &[f64], scale: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    init.iter().map(|&x| x + rng.random_range(-scale..scale)).collect()
}

/// `init + scale · N(0, 1)` per component (`scale * np_random.standard_normal(size)`).
pub fn normal_noise(init: &[f64], scale: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    init.iter()
        .map(|&x| x + scale * rng.sample::<f64, _>(StandardNormal))
        .collect()
}

/// `w · np.sum(np.square(action))` with a float32 action: the whole product in f32, widened.
pub fn action_cost(weight: f32, action: &[f32]) -> f64 {
    f64::from(weight * numpy_sum_of_squares(action))
}

/// Writes float64 values into `obs` from position `at` on, narrowed to f32; returns the end.
pub fn put(obs: &mut [f32], at: usize, values: impl IntoIterator<Item = f64>) -> usize {
    let mut end = at;
    for v in values {
        obs[end] = v as f32;
        end += 1;
    }
    end
}

/// `concatenate(qpos[skip:], clip(qvel, -c, c))` (no clip when `vel_clip` is None) at the start
/// of `obs`, the layout of every locomotion env with
/// `exclude_current_positions_from_observation`; returns the end.
pub fn put_qpos_qvel(sim: &Simulation, skip: usize, vel_clip: Option<f64>, obs: &mut [f32]) -> usize {
    let data = sim.data();
    let end = put(obs, 0, data.qpos()[skip..].iter().copied());
    let clip = |v: f64| match vel_clip {
        Some(c) => v.clamp(-c, c),
        None => v,
    };
    put(obs, end, data.qvel().iter().map(|&v| clip(v)))
}

/// Forward reward, ctrl cost and an optional healthy reward for the envs without contact
/// costs: `reward = (w_f·v + healthy) − ctrl` (the sum skipped when there is no healthy term).
pub fn forward_minus_ctrl(
    forward_weight: f64,
    x_velocity: f64,
    ctrl_cost: f64,
    healthy_reward: Option<f64>,
) -> (f64, RewardInfo) {
    let reward_forward = forward_weight * x_velocity;
    let reward = match healthy_reward {
        Some(h) => (reward_forward + h) - ctrl_cost,
        None => reward_forward - ctrl_cost,
    };
    let info = RewardInfo {
        x_velocity,
        reward_forward,
        reward_ctrl: -ctrl_cost,
        reward_survive: healthy_reward.unwrap_or(0.0),
        ..RewardInfo::default()
    };
    (reward, info)
}
