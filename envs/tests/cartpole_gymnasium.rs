//! Parity of our `CartPole-v1` with gymnasium's, step for step, bit for bit.
//!
//! For every reference episode: put our env in gymnasium's post-reset state (f64 bits), replay
//! gymnasium's actions, and require equal f32 observation bits, equal f64 state bits, equal
//! rewards and equal terminated/truncated flags at every step.
//!
//! The reference is produced by gymnasium itself (`tests/gym/cartpole_reference.py`), never
//! committed. It is read from `$SOAP_GYM_REFERENCE_DIR/cartpole_reference.json`, by default
//! `<workspace>/.build/testdata/`. If missing, the test generates it with
//! `<workspace>/.build/venv/bin/python` (made by `make gym-reference`); if that is impossible
//! the test fails: it never passes without comparing.
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::Deserialize;
use soap_envs::{make_env, Action, EnvError, EnvKind, Environment};

const FILE_NAME: &str = "cartpole_reference.json";

#[derive(Deserialize)]
struct Reference {
    gymnasium_version: String,
    episodes: Vec<Episode>,
}

#[derive(Deserialize)]
struct Episode {
    name: String,
    reset_seed: Option<u64>,
    initial_state_bits: [u64; 4],
    initial_obs_bits: [u32; 4],
    actions: Vec<usize>,
    obs_bits: Vec<[u32; 4]>,
    state_bits: Vec<[u64; 4]>,
    reward: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("envs/ lives inside the workspace")
        .to_path_buf()
}

fn reference_path(root: &Path) -> PathBuf {
    std::env::var_os("SOAP_GYM_REFERENCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join(".build").join("testdata"))
        .join(FILE_NAME)
}

/// Makes sure the reference file exists, generating it with the workspace venv if needed.
fn ensure_reference(root: &Path, path: &Path) -> Result<(), String> {
    if path.is_file() {
        return Ok(());
    }
    let python = root.join(".build").join("venv").join("bin").join("python");
    if !python.is_file() {
        return Err(format!("no gymnasium venv at {}", python.display()));
    }
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    }
    let status = Command::new(&python)
        .arg(Path::new("tests").join("gym").join("cartpole_reference.py"))
        .arg(path)
        .current_dir(root)
        .status()
        .map_err(|e| format!("cannot run {}: {e}", python.display()))?;
    if !status.success() || !path.is_file() {
        return Err(format!("cartpole_reference.py failed ({status})"));
    }
    Ok(())
}

fn load_reference() -> Reference {
    let root = workspace_root();
    let path = reference_path(&root);
    if let Err(why) = ensure_reference(&root, &path) {
        panic!(
            "CartPole gymnasium reference {} is missing and could not be generated ({why}); run `make gym-reference`",
            path.display()
        );
    }
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}; run `make gym-reference`", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| {
        panic!(
            "malformed {}: {e}; regenerate with `make gym-reference`",
            path.display()
        )
    })
}

/// Replays one episode; returns the number of steps compared or the first disagreement.
fn replay(ep: &Episode) -> Result<usize, String> {
    let n = ep.actions.len();
    for (what, len) in [
        ("obs_bits", ep.obs_bits.len()),
        ("state_bits", ep.state_bits.len()),
        ("reward", ep.reward.len()),
        ("terminated", ep.terminated.len()),
        ("truncated", ep.truncated.len()),
    ] {
        if len != n {
            return Err(format!("{what} has {len} entries for {n} actions"));
        }
    }
    let mut env = make_env("CartPole-v1").map_err(|e| e.to_string())?;
    let mut obs = [0.0f32; 4];
    // Our own RNG cannot reproduce numpy's PCG64 draw: reset for the episode bookkeeping,
    // then inject gymnasium's post-reset state.
    env.reset(ep.reset_seed, &mut obs);
    let EnvKind::CartPole(cartpole) = &mut env else {
        return Err("make_env(\"CartPole-v1\") did not build a CartPole".to_owned());
    };
    cartpole.set_state(ep.initial_state_bits.map(f64::from_bits));
    let initial_obs = cartpole.state().map(|v| (v as f32).to_bits());
    if initial_obs != ep.initial_obs_bits {
        return Err(format!(
            "initial obs {initial_obs:?} != gymnasium {:?}",
            ep.initial_obs_bits
        ));
    }
    for t in 0..n {
        let out = env
            .step(Action::Discrete(ep.actions[t]), &mut obs)
            .map_err(|e| format!("step {t}: {e}"))?;
        let EnvKind::CartPole(cartpole) = &env else {
            unreachable!("checked above")
        };
        let ours_state = cartpole.state().map(f64::to_bits);
        if ours_state != ep.state_bits[t] {
            return Err(format!(
                "step {t}: state {:?} != gymnasium {:?}",
                cartpole.state(),
                ep.state_bits[t].map(f64::from_bits)
            ));
        }
        let ours_obs = obs.map(f32::to_bits);
        if ours_obs != ep.obs_bits[t] {
            return Err(format!(
                "step {t}: obs {obs:?} != gymnasium {:?}",
                ep.obs_bits[t].map(f32::from_bits)
            ));
        }
        let theirs = (ep.reward[t], ep.terminated[t], ep.truncated[t]);
        if (out.reward, out.terminated, out.truncated) != theirs {
            return Err(format!(
                "step {t}: (reward, terminated, truncated) = {out:?} != gymnasium {theirs:?}"
            ));
        }
        let done = out.terminated || out.truncated;
        if done != (t + 1 == n) {
            return Err(format!("step {t}: done = {done} but the reference has {n} steps"));
        }
    }
    match env.step(Action::Discrete(0), &mut obs) {
        Err(EnvError::NeedsReset) => Ok(n),
        other => Err(format!("stepping after the end gave {other:?}, expected NeedsReset")),
    }
}

#[test]
fn cartpole_matches_gymnasium() {
    let reference = load_reference();
    assert!(
        reference.gymnasium_version.starts_with("1."),
        "reference made with gymnasium {}, expected 1.x; run `make gym-reference`",
        reference.gymnasium_version
    );
    let episodes = &reference.episodes;
    // Guard against a vacuous pass: the file must exercise every way an episode ends.
    let truncations = episodes.iter().filter(|e| e.truncated.last() == Some(&true)).count();
    let terminations = episodes.iter().filter(|e| e.terminated.last() == Some(&true)).count();
    assert!(
        truncations >= 1 && terminations >= 1,
        "reference lacks truncated/terminated episodes"
    );

    let mut failures = Vec::new();
    let mut steps = 0;
    for ep in episodes {
        match replay(ep) {
            Ok(n) => steps += n,
            Err(why) => failures.push(format!("{}: {why}", ep.name)),
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} episodes differ:\n{}",
        failures.len(),
        episodes.len(),
        failures.join("\n")
    );
    assert!(steps >= 1000, "only {steps} steps compared");
    eprintln!(
        "compared {steps} steps over {} episodes ({truncations} truncated, {terminations} terminated) with gymnasium {}",
        episodes.len(),
        reference.gymnasium_version
    );
}
