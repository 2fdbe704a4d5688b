//! `Reacher-v5` (gymnasium 1.4 defaults): a two-link arm reaching for a random target,
//!
//! ```text
//! obs    = [cos q[:2], sin q[:2], q[2:], q̇[:2], (fingertip − target)[:2]]   (10)
//! reward = −‖fingertip − target‖ − Σ a²                        (never terminates)
//! reset  : q = qpos0 + U(−0.1, 0.1), goal ~ U(−0.2, 0.2)² until ‖goal‖ < 0.2, q[-2:] = goal,
//!          q̇ = U(−0.005, 0.005) with q̇[-2:] = 0
//! ```
//! with frame skip 2 (dt = 0.02) and the 50-step time limit. Body positions are `xpos`
//! (gymnasium's `get_body_com`), the distance is `sqrt(dot(v, v))`.
use mujoco_rs::prelude::MjtObjBase;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use super::numpy_sum::numpy_sum_of_squares;
use super::simulation::Simulation;
use super::task::{put, uniform_noise, Evaluation, RewardInfo, Task, TaskSpec};

/// Half-width of the uniform goal proposal, and the goal's maximum norm.
const GOAL_RANGE: f64 = 0.2;
/// Half-width of the joint-angle noise.
const QPOS_NOISE: f64 = 0.1;
/// Half-width of the joint-velocity noise.
const QVEL_NOISE: f64 = 5e-3;

/// The `Reacher-v5` task.
pub struct Reacher;

/// `fingertip − target` in world coordinates (3 components).
fn fingertip_to_target(sim: &Simulation) -> [f64; 3] {
    let xpos = sim.data().xpos();
    let (tip, target) = (xpos[body(sim, "fingertip")], xpos[body(sim, "target")]);
    [tip[0] - target[0], tip[1] - target[1], tip[2] - target[2]]
}

/// Id of a body the task reads; `check` has verified the names exist.
fn body(sim: &Simulation, name: &str) -> usize {
    sim.model().name_to_id(MjtObjBase::mjOBJ_BODY, name).unwrap_or(0)
}

impl Task for Reacher {
    fn spec(&self) -> TaskSpec {
        TaskSpec {
            xml_file: "reacher.xml",
            frame_skip: 2,
            max_episode_steps: 50,
        }
    }

    fn check(&self, sim: &Simulation) -> Result<(), String> {
        for name in ["fingertip", "target"] {
            if sim.model().name_to_id(MjtObjBase::mjOBJ_BODY, name).is_none() {
                return Err(format!("Reacher model has no body named `{name}`"));
            }
        }
        if sim.nq() < 4 || sim.nv() < 2 {
            return Err("Reacher model needs two arm joints and two target coordinates".into());
        }
        Ok(())
    }

    fn obs_dim(&self, sim: &Simulation) -> usize {
        4 + (sim.nq() - 2) + 2 + 2
    }

    fn initial_state(&self, sim: &Simulation, rng: &mut ChaCha8Rng) -> (Vec<f64>, Vec<f64>) {
        let (nq, nv) = (sim.nq(), sim.nv());
        let mut qpos = uniform_noise(&sim.init_qpos(), QPOS_NOISE, rng);
        let goal = loop {
            let g = [
                rng.random_range(-GOAL_RANGE..GOAL_RANGE),
                rng.random_range(-GOAL_RANGE..GOAL_RANGE),
            ];
            if (g[0] * g[0] + g[1] * g[1]).sqrt() < GOAL_RANGE {
                break g;
            }
        };
        qpos[nq - 2..].copy_from_slice(&goal);
        let mut qvel = uniform_noise(&vec![0.0; nv], QVEL_NOISE, rng);
        qvel[nv - 2..].fill(0.0);
        (qpos, qvel)
    }

    fn observe(&self, sim: &Simulation, obs: &mut [f32]) {
        let (qpos, qvel) = (sim.data().qpos(), sim.data().qvel());
        let mut end = put(obs, 0, qpos[..2].iter().map(|q| q.cos()));
        end = put(obs, end, qpos[..2].iter().map(|q| q.sin()));
        end = put(obs, end, qpos[2..].iter().copied());
        end = put(obs, end, qvel[..2].iter().copied());
        let v = fingertip_to_target(sim);
        put(obs, end, v[..2].iter().copied());
    }

    fn evaluate(&self, sim: &Simulation, action: &[f32], _velocity: [f64; 2]) -> Evaluation {
        let v = fingertip_to_target(sim);
        let reward_dist = -((v[0] * v[0] + v[1] * v[1]) + v[2] * v[2]).sqrt();
        let reward_ctrl = f64::from(-numpy_sum_of_squares(action));
        let info = RewardInfo {
            reward_dist,
            reward_ctrl,
            ..RewardInfo::default()
        };
        Evaluation {
            reward: reward_dist + reward_ctrl,
            terminated: false,
            info,
        }
    }
}
