//! `Hopper-v5` (gymnasium 1.4 defaults): a one-legged planar hopper,
//!
//! ```text
//! obs     = [qpos[1:], clip(qvel, −10, 10)]                          (11)
//! healthy = all(−100 < [qpos, qvel][2:] < 100) ∧ 0.7 < z < ∞ ∧ −0.2 < θ < 0.2,  (z, θ) = qpos[1:3]
//! reward  = (1.0 · ẋ + 1.0 · healthy) − 1e−3 · Σ a²;   terminated = ¬healthy
//! reset   : qpos0 + U(−0.005, 0.005),  qvel = U(−0.005, 0.005)
//! ```
//! with frame skip 4 (dt = 0.008) and the 1000-step time limit.
use super::locomotion::{hopping, Locomotion};
use super::simulation::Simulation;
use super::task::open_interval;

/// `healthy_state_range` (open interval) for every state entry but root x and z.
const HEALTHY_STATE: (f64, f64) = (-100.0, 100.0);
/// `healthy_z_range` (open interval).
const HEALTHY_Z: (f64, f64) = (0.7, f64::INFINITY);
/// `healthy_angle_range` (open interval).
const HEALTHY_ANGLE: (f64, f64) = (-0.2, 0.2);

/// gymnasium's `is_healthy`.
fn is_healthy(sim: &Simulation) -> bool {
    let (qpos, qvel) = (sim.data().qpos(), sim.data().qvel());
    let state_ok = qpos[2..].iter().chain(qvel).all(|&s| open_interval(HEALTHY_STATE, s));
    state_ok && open_interval(HEALTHY_Z, qpos[1]) && open_interval(HEALTHY_ANGLE, qpos[2])
}

/// The `Hopper-v5` task.
pub const HOPPER: Locomotion = hopping("hopper.xml", is_healthy);
