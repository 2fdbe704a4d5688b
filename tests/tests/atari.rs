//! Atari through the gymnasium bridge against Stable-Baselines3 itself: from the same
//! seed and actions, `VecEnv::new("gym:BreakoutNoFrameskip-v4", 1, seed)` must show the agent
//! exactly what SB3's `make_atari_env` + `VecFrameStack(4)` + `VecTransposeImage` show it:
//! byte-equal stacked frames (every observation and the terminal stack of every done step),
//! equal clipped rewards and done flags, and the same finished games (raw score, agent steps).
//!
//! The reference is SB3's own run (tests/gym/atari_reference.py), never committed: `make setup`
//! writes it into `<workspace>/.build/testdata/` (or `$SOAP_GYM_REFERENCE_DIR`). Without it
//! this test fails, naming `make setup`: it never passes without comparing.
#![cfg(feature = "gym")]

use serde::Deserialize;
use soap_envs::gym::{configure, GymParams};
use soap_envs::{Space, VecEnv, VecStep};
use soap_tests::workspace_root;
use std::path::PathBuf;

#[derive(Deserialize)]
struct Reference {
    versions: serde_json::Value,
    games: Vec<Game>,
}

#[derive(Deserialize)]
struct Game {
    id: String,
    /// SB3's `AtariWrapper(terminal_on_life_loss)` of this run (absent in older files: on).
    #[serde(default = "life_loss_default")]
    terminal_on_life_loss: bool,
    seed: u64,
    steps: usize,
    actions: Vec<usize>,
    reset_obs: Vec<u8>,
    reward: Vec<f32>,
    done: Vec<bool>,
    episodes: Vec<Episode>,
    obs_file: String,
    final_file: String,
    done_without_game_over: usize,
}

#[derive(Deserialize)]
struct Episode {
    step: usize,
    score: f64,
    /// SB3's Monitor length: emulator frames (not compared; our lengths are agent steps).
    #[allow(dead_code)]
    frames: u64,
    agent_steps: u64,
}

const STACK: usize = 4 * 84 * 84;

fn life_loss_default() -> bool {
    true
}

fn reference_dir() -> PathBuf {
    std::env::var_os("SOAP_GYM_REFERENCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join(".build").join("testdata"))
}

fn read(dir: &std::path::Path, name: &str) -> Vec<u8> {
    let path = dir.join(name);
    std::fs::read(&path).unwrap_or_else(|e| {
        panic!(
            "cannot read the Atari reference {} ({e}): run `make setup` (it runs tests/gym/atari_reference.py)",
            path.display()
        )
    })
}

/// The observation as the bytes it must hold: every value an integer in 0..=255.
fn as_bytes(obs: &[f32], what: &str) -> Vec<u8> {
    obs.iter()
        .map(|&v| {
            assert!(
                (0.0..=255.0).contains(&v) && v.fract() == 0.0,
                "{what}: {v} is not a raw pixel value"
            );
            v as u8
        })
        .collect()
}

/// Where two stacks first differ, for a readable failure.
fn first_difference(got: &[u8], want: &[u8]) -> Option<(usize, usize, usize, u8, u8)> {
    let i = got.iter().zip(want).position(|(a, b)| a != b)?;
    Some((i / (84 * 84), i / 84 % 84, i % 84, got[i], want[i]))
}

#[test]
fn atari_preprocessing_matches_sb3() {
    let dir = reference_dir();
    let header = read(&dir, "atari_reference.json");
    let reference: Reference = serde_json::from_slice(&header).expect("atari_reference.json parses");
    eprintln!("reference from {}", reference.versions);
    assert!(reference.games.len() >= 4, "four games (make setup writes them)");
    assert!(
        reference.games.iter().any(|g| !g.terminal_on_life_loss)
            && reference.games.iter().any(|g| g.id.starts_with("ALE/")),
        "the reference covers terminal_on_life_loss = False and an ALE/*-v5 id"
    );
    assert!(
        reference.games[0].done_without_game_over >= 1 && !reference.games[0].episodes.is_empty(),
        "the reference must include a life loss and a finished game"
    );
    for game in &reference.games {
        let id = format!("gym:{}", game.id);
        let obs_all = read(&dir, &game.obs_file);
        let final_all = read(&dir, &game.final_file);
        assert_eq!(obs_all.len(), game.steps * STACK, "{id}: obs file size");
        assert_eq!(game.actions.len(), game.steps);

        // SB3's wrapper flag as the config key; an ALE/*-v5 id gets frameskip=1 by itself.
        configure(&GymParams {
            terminal_on_life_loss: (!game.terminal_on_life_loss).then_some(false),
            ..GymParams::default()
        });
        let mut venv = VecEnv::new(&id, 1, game.seed).unwrap_or_else(|e| panic!("{id}: {e}"));
        assert_eq!(venv.image_shape(), Some([4, 84, 84]), "{id}");
        assert_eq!(venv.frame_stack(), 4, "{id}");
        assert!(venv.reports_games(), "{id}");
        match venv.observation_space() {
            Space::Box { low, high } => {
                assert_eq!(low.len(), STACK);
                assert!(low.iter().all(|&v| v == 0.0) && high.iter().all(|&v| v == 255.0));
            }
            other => panic!("{id}: observation space {other:?}"),
        }
        assert_eq!(as_bytes(venv.obs(), "reset"), game.reset_obs, "{id}: first observation");

        let mut out = VecStep::default();
        let mut finals = final_all.chunks_exact(STACK);
        let mut games = Vec::new();
        for t in 0..game.steps {
            venv.step(&[game.actions[t] as f32], &mut out)
                .unwrap_or_else(|e| panic!("{id} step {t}: {e}"));
            let done = out.terminated[0] || out.truncated[0];
            assert_eq!(out.reward[0], game.reward[t], "{id} step {t}: clipped reward");
            assert_eq!(done, game.done[t], "{id} step {t}: done");
            if done {
                let want = finals
                    .next()
                    .unwrap_or_else(|| panic!("{id} step {t}: a done SB3 did not have"));
                let got = as_bytes(&out.final_obs, "final");
                assert!(
                    got == want,
                    "{id} step {t}: terminal stack differs at (frame, row, col, ours, SB3's) {:?}",
                    first_difference(&got, want)
                );
            }
            let got = as_bytes(venv.obs(), "obs");
            let want = &obs_all[t * STACK..(t + 1) * STACK];
            assert!(
                got == want,
                "{id} step {t}: observation differs at (frame, row, col, ours, SB3's) {:?}",
                first_difference(&got, want)
            );
            games.extend(out.episodes.iter().map(|e| (t, e.ret, e.len)));
        }
        assert!(finals.next().is_none(), "{id}: SB3 had more done steps");
        let want: Vec<_> = game.episodes.iter().map(|e| (e.step, e.score, e.agent_steps)).collect();
        assert_eq!(games, want, "{id}: finished games (step, raw score, agent steps)");
        eprintln!(
            "{id}: {} steps equal, {} dones ({} lives lost), games {games:?}",
            game.steps,
            game.done.iter().filter(|d| **d).count(),
            game.done_without_game_over
        );
    }

    configure(&GymParams::default());

    // A checkpoint keeps the stack's shape; the restored env restarts a fresh game.
    let mut venv = VecEnv::new("gym:BreakoutNoFrameskip-v4", 1, 9).unwrap();
    let mut out = VecStep::default();
    for t in 0..20 {
        venv.step(&[(t % 4) as f32], &mut out).unwrap();
    }
    let mut restored: VecEnv = serde_json::from_str(&serde_json::to_string(&venv).unwrap()).unwrap();
    assert_eq!(restored.restart_restored().unwrap(), [0]);
    assert_eq!((restored.image_shape(), restored.frame_stack()), (Some([4, 84, 84]), 4));
    assert!(restored.reports_games());
    let obs = restored.obs();
    assert!(obs[..3 * 84 * 84].iter().all(|&v| v == 0.0) && obs[3 * 84 * 84..].iter().any(|&v| v > 0.0));
    restored.step(&[1.0], &mut out).unwrap();

    // Turned off, the same game is the bridge's plain image observation again (/255 like any
    // uint8 image, no stacking, episodes are the env's own).
    configure(&GymParams {
        atari: Some(false),
        ..GymParams::default()
    });
    let raw = VecEnv::new("gym:BreakoutNoFrameskip-v4", 1, 1).unwrap();
    assert_eq!(raw.observation_space().raw_dim(), 210 * 160 * 3);
    assert!(!raw.reports_games() && raw.image_shape().is_none() && raw.frame_stack() == 1);
    assert!(raw.obs().iter().all(|v| (0.0..=1.0).contains(v)));
    // Asking for Atari preprocessing on a non-ALE env is a clear error.
    configure(&GymParams {
        atari: Some(true),
        ..GymParams::default()
    });
    let err = VecEnv::new("gym:CartPole-v1", 1, 1).unwrap_err().to_string();
    assert!(err.contains("not an ALE game") && !err.contains('\n'), "{err}");
    // So is the life-loss flag there, and a v5 game asked to skip frames under the
    // preprocessing's own skip (4 × 4 frames a step).
    configure(&GymParams {
        terminal_on_life_loss: Some(false),
        ..GymParams::default()
    });
    let err = VecEnv::new("gym:CartPole-v1", 1, 1).unwrap_err().to_string();
    assert!(err.contains("terminal_on_life_loss") && !err.contains('\n'), "{err}");
    configure(&GymParams {
        kwargs: toml::from_str("frameskip = 4").unwrap(),
        ..GymParams::default()
    });
    let err = VecEnv::new("gym:ALE/Breakout-v5", 1, 1).unwrap_err().to_string();
    assert!(err.contains("frameskip = 1") && !err.contains('\n'), "{err}");
    configure(&GymParams::default());
}
