//! The built-in envs by id: [`EnvKind`], one enum over every env so a vector env serialises
//! into a checkpoint, and [`make_env`], which builds one from its id.
use serde::{Deserialize, Serialize};

use super::cartpole::CartPole;
use super::corridor::Corridor;
use super::environment::{Action, Environment, StepOutcome};
use super::error::EnvError;
#[cfg(feature = "gym")]
use super::gym::GymEnv;
#[cfg(feature = "mujoco")]
use super::mujoco::MujocoEnv;
use super::mujoco::MujocoTask;
use super::render::Frame;
use super::space::Space;

/// Every built-in env, so a whole vector env (including RNG state) serialises into a
/// checkpoint and restores bit-for-bit.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub enum EnvKind {
    /// `corridor-l{L}`: the paper's memory task.
    Corridor(Corridor),
    /// `CartPole-v1`: gymnasium's classic-control cart-pole with its 500-step limit.
    CartPole(CartPole),
    /// The gymnasium v5 MuJoCo envs (`HalfCheetah-v5`, ...).
    #[cfg(feature = "mujoco")]
    Mujoco(MujocoEnv),
    /// `gym:ID`: a gymnasium env through the embedded interpreter (checkpoints keep only how
    /// to rebuild it, see [`GymEnv`]).
    #[cfg(feature = "gym")]
    Gym(GymEnv),
}

impl EnvKind {
    /// The id this env was built from, so a restored vector env can report what it runs.
    pub fn id(&self) -> String {
        match self {
            EnvKind::Corridor(env) => format!("corridor-l{}", env.length()),
            EnvKind::CartPole(_) => CARTPOLE_ID.to_owned(),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.kind().id().to_owned(),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.id().to_owned(),
        }
    }
}

impl Environment for EnvKind {
    fn observation_space(&self) -> Space {
        match self {
            EnvKind::Corridor(env) => env.observation_space(),
            EnvKind::CartPole(env) => env.observation_space(),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.observation_space(),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.observation_space(),
        }
    }

    fn action_space(&self) -> Space {
        match self {
            EnvKind::Corridor(env) => env.action_space(),
            EnvKind::CartPole(env) => env.action_space(),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.action_space(),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.action_space(),
        }
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        match self {
            EnvKind::Corridor(env) => env.reset(seed, obs),
            EnvKind::CartPole(env) => env.reset(seed, obs),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.reset(seed, obs),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.reset(seed, obs),
        }
    }

    fn step(&mut self, action: Action<'_>, obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        match self {
            EnvKind::Corridor(env) => env.step(action, obs),
            EnvKind::CartPole(env) => env.step(action, obs),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.step(action, obs),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.step(action, obs),
        }
    }

    fn render(&mut self) -> Result<Option<Frame>, EnvError> {
        match self {
            EnvKind::Corridor(env) => env.render(),
            EnvKind::CartPole(env) => env.render(),
            #[cfg(feature = "mujoco")]
            EnvKind::Mujoco(env) => env.render(),
            #[cfg(feature = "gym")]
            EnvKind::Gym(env) => env.render(),
        }
    }

    fn take_error(&mut self) -> Option<EnvError> {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.take_error();
        }
        None
    }

    fn take_restart_seed(&mut self, member: (usize, usize)) -> Option<u64> {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.take_restart_seed(member);
        }
        let _ = member;
        None
    }

    fn image_shape(&self) -> Option<[usize; 3]> {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.image_shape();
        }
        None
    }

    fn frame_stack(&self) -> usize {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.frame_stack();
        }
        1
    }

    fn reports_games(&self) -> bool {
        #[cfg(feature = "gym")]
        if let EnvKind::Gym(env) = self {
            return env.reports_games();
        }
        false
    }
}

/// The gymnasium id of the cart-pole env.
const CARTPOLE_ID: &str = "CartPole-v1";
/// Prefix of the corridor id pattern `corridor-l{L}`.
const CORRIDOR_PREFIX: &str = "corridor-l";

/// Build from an env id: `corridor-l{L}` (any L >= 1, decimal without sign or leading zeros,
/// so each corridor has exactly one id), `CartPole-v1`, the MuJoCo ids, and `gym:ID` (the
/// bridge, built with the process's [`super::gym::params`]). Unknown or malformed id ->
/// [`EnvError::UnknownId`], whose Display is one line naming the id and listing the known
/// ids/patterns. The env is not reset yet: call `reset` before `step`.
pub fn make_env(id: &str) -> Result<EnvKind, EnvError> {
    make_member(id, 0, 0)
}

/// [`make_env`] for member `index` of a vector env of `of` envs: a bridged env lives in the env
/// host process of that member when the process hosts its envs (`gym::host`).
pub fn make_member(id: &str, index: usize, of: usize) -> Result<EnvKind, EnvError> {
    let unknown = || EnvError::UnknownId { id: id.to_owned() };
    if id == CARTPOLE_ID {
        return Ok(EnvKind::CartPole(CartPole::new()));
    }
    if let Some(task) = MujocoTask::from_id(id) {
        return make_mujoco(task);
    }
    if id.starts_with(super::gym::GYM_PREFIX) {
        if super::gym::gym_id(id).is_none() {
            return Err(unknown());
        }
        return make_gym(id, index, of);
    }
    if let Some(digits) = id.strip_prefix(CORRIDOR_PREFIX) {
        let canonical = !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) && !digits.starts_with('0');
        if !canonical {
            return Err(unknown());
        }
        let length: usize = digits.parse().map_err(|_| unknown())?;
        return Corridor::new(length).map(EnvKind::Corridor).map_err(|_| unknown());
    }
    Err(unknown())
}

/// A MuJoCo env (needs the `mujoco` feature and the assets from `make mujoco-setup`).
#[cfg(feature = "mujoco")]
fn make_mujoco(task: MujocoTask) -> Result<EnvKind, EnvError> {
    MujocoEnv::new(task).map(EnvKind::Mujoco)
}

/// Without the `mujoco` feature: a clear error naming the setup target.
#[cfg(not(feature = "mujoco"))]
fn make_mujoco(task: MujocoTask) -> Result<EnvKind, EnvError> {
    Err(EnvError::MujocoUnavailable {
        id: task.id().to_owned(),
    })
}

/// A bridged gymnasium env (needs the `gym` feature).
#[cfg(feature = "gym")]
fn make_gym(id: &str, index: usize, of: usize) -> Result<EnvKind, EnvError> {
    GymEnv::member(id, index, of).map(EnvKind::Gym)
}

/// Without the `gym` feature: a clear error naming the build.
#[cfg(not(feature = "gym"))]
fn make_gym(id: &str, _index: usize, _of: usize) -> Result<EnvKind, EnvError> {
    Err(EnvError::GymUnavailable { id: id.to_owned() })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_ids_build_and_report_their_id() {
        for id in [
            "corridor-l1",
            "corridor-l3",
            "corridor-l20",
            "corridor-l100",
            "CartPole-v1",
        ] {
            let env = make_env(id).unwrap();
            assert_eq!(env.id(), id);
        }
        assert_eq!(make_env("corridor-l7").unwrap().observation_space(), Space::Discrete(5));
        assert_eq!(make_env("CartPole-v1").unwrap().action_space(), Space::Discrete(2));
    }

    #[test]
    fn malformed_ids_are_rejected_with_one_line_listing_known_ids() {
        for id in [
            "corridor-l0",
            "corridor-lx",
            "corridor-l",
            "corridor-l-3",
            "corridor-l+3",
            "corridor-l03",
            "corridor-l3 ",
            "corridor-l99999999999999999999999",
            "cartpole-v1",
            "CartPole-v0",
            "",
        ] {
            let err = make_env(id).unwrap_err();
            assert!(
                matches!(&err, EnvError::UnknownId { id: got } if got == id),
                "{id}: {err}"
            );
            let msg = err.to_string();
            assert!(!msg.contains('\n'), "{msg}");
            assert!(msg.contains(&format!("`{id}`")), "{msg}");
            assert!(msg.contains("corridor-l{L}") && msg.contains("CartPole-v1"), "{msg}");
        }
    }

    #[cfg(not(feature = "mujoco"))]
    #[test]
    fn mujoco_ids_without_the_feature_name_the_setup_target() {
        let msg = make_env("HalfCheetah-v5").unwrap_err().to_string();
        assert!(msg.contains("make mujoco-setup") && !msg.contains('\n'), "{msg}");
    }

    #[cfg(not(feature = "gym"))]
    #[test]
    fn gym_ids_without_the_feature_name_the_build() {
        let msg = make_env("gym:CartPole-v1").unwrap_err().to_string();
        assert!(msg.contains("feature `gym`") && !msg.contains('\n'), "{msg}");
    }

    #[test]
    fn empty_gym_ids_are_unknown() {
        for id in ["gym:", "gym: "] {
            assert!(matches!(make_env(id), Err(EnvError::UnknownId { .. })), "{id}");
        }
    }

    #[test]
    fn step_before_reset_needs_reset() {
        for id in ["corridor-l3", "CartPole-v1"] {
            let mut env = make_env(id).unwrap();
            let mut obs = vec![0.0; env.observation_space().raw_dim()];
            let err = env.step(Action::Discrete(0), &mut obs).unwrap_err();
            assert!(matches!(err, EnvError::NeedsReset), "{id}: {err}");
        }
    }

    #[test]
    fn env_kind_round_trips_through_serde_with_its_rng() {
        for id in ["corridor-l4", "CartPole-v1"] {
            let mut env = make_env(id).unwrap();
            let mut obs = vec![0.0; env.observation_space().raw_dim()];
            env.reset(Some(11), &mut obs);
            env.step(Action::Discrete(1), &mut obs).unwrap();
            let mut restored: EnvKind = serde_json::from_str(&serde_json::to_string(&env).unwrap()).unwrap();
            let (mut a, mut b) = (obs.clone(), obs.clone());
            for _ in 0..30 {
                let (ra, rb) = (
                    env.step(Action::Discrete(0), &mut a),
                    restored.step(Action::Discrete(0), &mut b),
                );
                assert_eq!(a, b);
                match (ra, rb) {
                    (Ok(x), Ok(y)) => assert_eq!(x, y),
                    (Err(_), Err(_)) => {
                        env.reset(None, &mut a);
                        restored.reset(None, &mut b);
                        assert_eq!(a, b, "{id}: RNG state restored");
                    }
                    other => panic!("{id}: diverged {other:?}"),
                }
            }
        }
    }
}
