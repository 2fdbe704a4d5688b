//! `Walker2d-v5` (gymnasium 1.4 defaults, `walker2d_v5.xml`): a planar biped,
//!
//! ```text
//! obs     = [qpos[1:], clip(qvel, −10, 10)]                          (17)
//! healthy = 0.8 < z < 2.0 ∧ −1 < θ < 1,  (z, θ) = qpos[1:3]
//! reward  = (1.0 · ẋ + 1.0 · healthy) − 1e−3 · Σ a²;   terminated = ¬healthy
//! reset   : qpos0 + U(−0.005, 0.005),  qvel = U(−0.005, 0.005)
//! ```
//! with frame skip 4 (dt = 0.008) and the 1000-step time limit.
use super::locomotion::{hopping, Locomotion};
use super::simulation::Simulation;
use super::task::open_interval;

/// `healthy_z_range` (open interval).
const HEALTHY_Z: (f64, f64) = (0.8, 2.0);
/// `healthy_angle_range` (open interval).
const HEALTHY_ANGLE: (f64, f64) = (-1.0, 1.0);

/// gymnasium's `is_healthy`.
fn is_healthy(sim: &Simulation) -> bool {
    let qpos = sim.data().qpos();
    open_interval(HEALTHY_Z, qpos[1]) && open_interval(HEALTHY_ANGLE, qpos[2])
}

/// The `Walker2d-v5` task.
pub const WALKER2D: Locomotion = hopping("walker2d_v5.xml", is_healthy);
