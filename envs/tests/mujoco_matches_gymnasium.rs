//! Parity of the MuJoCo envs with gymnasium 1.4's v5 envs on MuJoCo 3.17, step for step
//! (`mujoco_matches_gymnasium`), and bit-exact continuation after a checkpoint round trip
//! (`mujoco_checkpoint_round_trip_continues_bit_for_bit`).
//!
//! The reference (`tests/gym/mujoco_reference.py`, run by `make mujoco-setup`) plays 1000
//! seeded random actions per env through `gym.make(id)` and resets after every terminated or
//! truncated step. For every episode we inject gymnasium's post-reset qpos/qvel
//! ([`MujocoEnv::reset_to_state`]), replay its actions, and require the same f32 observation
//! bits and terminated/truncated flags at every step, so terminations, resets and the time limit
//! (1000 steps; 50 for Reacher) are all covered. Rewards are bit-exact too, except the terms
//! that gymnasium computes through a BLAS reduction (see [`reward_ulps`]): those are compared
//! within a stated number of ulps, because the reference's bits depend on the CPU it ran on.
//!
//! The file is `$SOAP_MUJOCO_REFERENCE`, by default `<workspace>/.build/testdata/
//! mujoco_reference.json`. With the `mujoco` feature on, a missing file fails the test: it
//! never passes without comparing.

/// Distance in units in the last place between two f64s: how many representable doubles lie
/// between them (0 for equal values, +0 vs -0 included; `u64::MAX` if either is NaN).
fn ulp_distance(a: f64, b: f64) -> u64 {
    if a.is_nan() || b.is_nan() {
        return u64::MAX;
    }
    // Maps the bit patterns onto a line ordered like the values: positives keep their bits,
    // negatives are mirrored below zero, so neighbouring doubles are neighbouring integers.
    fn ordered(x: f64) -> i128 {
        let bits = x.to_bits() as i64;
        i128::from(if bits < 0 { i64::MIN - bits } else { bits })
    }
    u64::try_from((ordered(a) - ordered(b)).unsigned_abs()).unwrap_or(u64::MAX)
}

/// How far a reward may be from gymnasium's, in ulps, for `env_id`.
///
/// Zero (bit-exact) except for Reacher-v5: its `reward_dist` is `-np.linalg.norm(vec)`, and
/// numpy's norm of a vector is `sqrt(dot(x, x))` through the BLAS `ddot`, whose kernel
/// OpenBLAS picks by CPU at run time (AVX-512 kernels sum in another order than AVX2 ones). On a
/// 2 GHz AVX-512 Xeon the bit-exact comparison failed with `Reacher-v5 episode 0 step 25: reward
/// -0.4231276274559962 vs -0.42312762745599614` (1 ulp). Reordering the sum of three squares
/// changes the dot by at most 2 ulps, the square root halves that relative error, and the
/// weight and the (same-signed) control cost add at most one rounding each: 4 ulps covers it.
/// The other v5 rewards we port use `np.sum` (numpy's own pairwise sum, identical on every CPU)
/// and elementwise operations only, and Reacher's `norm(goal)` at reset is not compared here
/// (the reference's reset state is injected), so everything else stays bitwise.
fn reward_ulps(env_id: &str) -> u64 {
    match env_id {
        "Reacher-v5" => 4,
        _ => 0,
    }
}

#[test]
fn ulp_bound_accepts_one_ulp_and_refuses_five() {
    // The pair from the AVX-512 machine: one ulp apart, not equal.
    let (ours, theirs) = (-0.4231276274559962_f64, -0.42312762745599614_f64);
    assert_ne!(ours.to_bits(), theirs.to_bits());
    assert_eq!(ulp_distance(ours, theirs), 1);
    assert!(ulp_distance(ours, theirs) <= reward_ulps("Reacher-v5"));
    // Five representable doubles away is refused, as is any difference where bits are required.
    let five_away = f64::from_bits(theirs.to_bits() + 5);
    assert_eq!(ulp_distance(theirs, five_away), 5);
    assert!(ulp_distance(theirs, five_away) > reward_ulps("Reacher-v5"));
    assert!(ulp_distance(ours, theirs) > reward_ulps("HalfCheetah-v5"));
    // Symmetric, across zero, and NaN is never close.
    assert_eq!(ulp_distance(theirs, ours), 1);
    assert_eq!(ulp_distance(0.0, -0.0), 0);
    assert_eq!(ulp_distance(f64::from_bits(1), -f64::from_bits(1)), 2);
    assert_eq!(ulp_distance(f64::NAN, f64::NAN), u64::MAX);
    assert_eq!(ulp_distance(f64::MAX, f64::INFINITY), 1);
}

#[cfg(feature = "mujoco")]
mod parity {
    use super::{reward_ulps, ulp_distance};

    use std::path::{Path, PathBuf};

    use serde::Deserialize;
    use soap_envs::mujoco::{MujocoEnv, MujocoTask};
    use soap_envs::{Action, EnvKind, Environment};

    #[derive(Deserialize)]
    struct Reference {
        gymnasium_version: String,
        mujoco_version: String,
        envs: Vec<EnvReference>,
    }

    #[derive(Deserialize)]
    struct EnvReference {
        env_id: String,
        episodes: Vec<Episode>,
    }

    #[derive(Deserialize)]
    struct Episode {
        qpos_bits: Vec<u64>,
        qvel_bits: Vec<u64>,
        reset_obs_bits: Vec<u32>,
        action_bits: Vec<Vec<u32>>,
        obs_bits: Vec<Vec<u32>>,
        reward_bits: Vec<u64>,
        terminated: Vec<bool>,
        truncated: Vec<bool>,
    }

    fn reference_path() -> PathBuf {
        std::env::var_os("SOAP_MUJOCO_REFERENCE")
            .map(PathBuf::from)
            .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../.build/testdata/mujoco_reference.json"))
    }

    fn load_reference() -> Reference {
        let path = reference_path();
        let text = std::fs::read_to_string(&path).unwrap_or_else(|err| {
            panic!(
                "MuJoCo reference {} unreadable ({err}): run `make mujoco-setup` (the `mujoco` \
                 feature is on, so this test must compare)",
                path.display()
            )
        });
        let reference: Reference = serde_json::from_str(&text).expect("reference JSON parses");
        assert_eq!(reference.gymnasium_version, "1.4.0");
        assert_eq!(reference.mujoco_version, "3.17.0");
        reference
    }

    fn f64s(bits: &[u64]) -> Vec<f64> {
        bits.iter().map(|&b| f64::from_bits(b)).collect()
    }

    fn obs_bits(obs: &[f32]) -> Vec<u32> {
        obs.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn mujoco_matches_gymnasium() {
        let reference = load_reference();
        let ids: Vec<&str> = reference.envs.iter().map(|e| e.env_id.as_str()).collect();
        let expected: Vec<&str> = MujocoTask::ALL.iter().map(|t| t.id()).collect();
        assert_eq!(ids, expected, "the reference covers every env");
        for env_ref in &reference.envs {
            let task = MujocoTask::from_id(&env_ref.env_id).expect("known id");
            let mut env = MujocoEnv::new(task).expect("model loads");
            let mut obs = vec![0.0f32; env.observation_space().raw_dim()];
            let mut steps = 0;
            for (e, ep) in env_ref.episodes.iter().enumerate() {
                let id = &env_ref.env_id;
                env.reset_to_state(&f64s(&ep.qpos_bits), &f64s(&ep.qvel_bits), &mut obs)
                    .expect("reference state fits the model");
                assert_eq!(obs_bits(&obs), ep.reset_obs_bits, "{id} episode {e}: reset observation");
                for t in 0..ep.action_bits.len() {
                    let action: Vec<f32> = ep.action_bits[t].iter().map(|&b| f32::from_bits(b)).collect();
                    let out = env.step(Action::Continuous(&action), &mut obs).expect("step");
                    let at = format!("{id} episode {e} step {t}");
                    assert_eq!(obs_bits(&obs), ep.obs_bits[t], "{at}: observation");
                    let theirs = f64::from_bits(ep.reward_bits[t]);
                    let ulps = ulp_distance(out.reward, theirs);
                    assert!(
                        ulps <= reward_ulps(id),
                        "{at}: reward {} vs {theirs} ({ulps} ulps apart, {} allowed)",
                        out.reward,
                        reward_ulps(id)
                    );
                    assert_eq!(out.terminated, ep.terminated[t], "{at}: terminated");
                    assert_eq!(out.truncated, ep.truncated[t], "{at}: truncated");
                    steps += 1;
                }
            }
            assert_eq!(steps, 1000, "{}: 1000 reference steps", env_ref.env_id);
        }
    }

    #[test]
    fn mujoco_checkpoint_round_trip_continues_bit_for_bit() {
        for task in MujocoTask::ALL {
            let mut env = EnvKind::Mujoco(MujocoEnv::new(task).expect("model loads"));
            let dim = env.observation_space().raw_dim();
            let act_dim = env.action_space().raw_dim();
            let (mut a, mut b) = (vec![0.0f32; dim], vec![0.0f32; dim]);
            env.reset(Some(3), &mut a);
            // Deterministic, bounded pseudo-random actions.
            let action = |t: usize| -> Vec<f32> {
                (0..act_dim)
                    .map(|i| (((t * 7 + i * 13) % 17) as f32 / 8.0 - 1.0) * 0.9)
                    .collect()
            };
            let step =
                |env: &mut EnvKind, obs: &mut Vec<f32>, t: usize| match env.step(Action::Continuous(&action(t)), obs) {
                    Ok(out) if !out.done() => Some(out),
                    Ok(out) => {
                        env.reset(None, obs);
                        Some(out)
                    }
                    Err(err) => panic!("{}: {err}", task.id()),
                };
            for t in 0..25 {
                step(&mut env, &mut a, t);
            }
            let text = serde_json::to_string(&env).expect("serialise");
            let mut restored: EnvKind = serde_json::from_str(&text).expect("deserialise");
            b.copy_from_slice(&a);
            for t in 25..120 {
                let (x, y) = (step(&mut env, &mut a, t), step(&mut restored, &mut b, t));
                assert_eq!(obs_bits(&a), obs_bits(&b), "{} step {t}: observation", task.id());
                let (x, y) = (x.unwrap(), y.unwrap());
                assert_eq!(x.reward.to_bits(), y.reward.to_bits(), "{} step {t}: reward", task.id());
                assert_eq!((x.terminated, x.truncated), (y.terminated, y.truncated));
            }
        }
    }
}
