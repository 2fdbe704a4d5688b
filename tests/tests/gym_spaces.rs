//! The gymnasium bridge's spaces against gymnasium itself: envs of our
//! own (tests/gym/soap_test_envs.py) with each observation space log what they emit and the
//! actions they receive; the bridge's observations must equal `gymnasium.spaces.flatten` of
//! the logged ones (tests/gym/flatten_reference.py, image leaves / 255 as SB3) bit for bit, and
//! the actions must arrive unchanged (Discrete as start + index, Box clipped to its bounds).
#![cfg(feature = "gym")]

use soap_envs::gym::{configure, GymParams};
use soap_envs::{make_env, Action, EnvError, Environment, Space};
use soap_tests::{scratch_dir, venv_python, workspace_root};
use std::process::Command;

const KINDS: [&str; 7] = [
    "Box",
    "Discrete",
    "MultiBinary",
    "MultiDiscrete",
    "Dict",
    "Tuple",
    "Image",
];

/// Widths of `gymnasium.spaces.flatdim` for each kind (independent of the bridge's own count).
fn flatdim(kind: &str) -> usize {
    match kind {
        "Box" => 6,
        "Discrete" => 5,
        "MultiBinary" => 4,
        "MultiDiscrete" => 9,
        "Dict" => 2 + 3 + 3,
        "Tuple" => 2 + 3,
        "Image" => 4 + 24,
        other => panic!("{other}"),
    }
}

fn params(kwargs: &str) -> GymParams {
    toml::from_str(&format!("imports = [\"soap_test_envs\"]\n[kwargs]\n{kwargs}")).unwrap()
}

fn python_path() {
    // Before the interpreter starts (the first gym: env): where soap_test_envs.py lives.
    std::env::set_var("PYTHONPATH", workspace_root().join("tests").join("gym"));
}

#[test]
fn gym_spaces_flatten_as_gymnasium() {
    let Some(python) = venv_python("gym_spaces_flatten_as_gymnasium") else {
        return;
    };
    python_path();
    let dir = scratch_dir("gym-spaces");
    for kind in KINDS {
        for action in ["discrete", "box"] {
            let log = dir.join(format!("{kind}-{action}.jsonl"));
            configure(&params(&format!(
                "action = \"{action}\"\nlog = \"{}\"\nlength = 4",
                log.display()
            )));
            let mut env = make_env(&format!("gym:SoapSpaces-{kind}-v0")).unwrap_or_else(|e| panic!("{kind}: {e}"));
            let dim = env.observation_space().raw_dim();
            assert_eq!(dim, flatdim(kind), "{kind}: flatdim");
            let mut seen = Vec::new();
            let mut sent = Vec::new();
            let mut obs = vec![f32::NAN; dim];
            env.reset(Some(11), &mut obs);
            seen.push(obs.clone());
            for t in 0..6 {
                let box_action = [1.7 - 0.9 * t as f32, -0.3 + 0.2 * t as f32];
                let a = match env.action_space() {
                    Space::Discrete(n) => {
                        assert_eq!(n, 3);
                        Action::Discrete(t % 3)
                    }
                    Space::Box { low, high } => {
                        assert_eq!((low, high), (vec![-1.0, 0.0], vec![1.0, 0.5]));
                        Action::Continuous(&box_action)
                    }
                };
                let out = env.step(a, &mut obs).unwrap();
                seen.push(obs.clone());
                sent.push(match a {
                    Action::Discrete(i) => vec![(i + 1) as f32],
                    Action::Continuous(v) => vec![v[0].clamp(-1.0, 1.0), v[1].clamp(0.0, 0.5)],
                });
                assert_eq!(out.reward, ((t % 4) + 1) as f64, "{kind}: reward");
                if out.done() {
                    assert!(out.truncated && t % 4 == 3, "{kind}: truncated at length 4");
                    env.reset(None, &mut obs);
                    seen.push(obs.clone());
                    sent.push(Vec::new());
                }
            }
            let out = Command::new(&python)
                .arg(workspace_root().join("tests/gym/flatten_reference.py"))
                .args([kind, log.to_str().unwrap()])
                .output()
                .expect("run flatten_reference.py");
            assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
            let reference: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            let expected: Vec<Vec<f32>> = serde_json::from_value(reference["obs"].clone()).unwrap();
            assert_eq!(
                expected.len(),
                seen.len(),
                "{kind}: one logged observation per reset/step"
            );
            for (t, (got, want)) in seen.iter().zip(&expected).enumerate() {
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(got),
                    bits(want),
                    "{kind}/{action}: observation {t}: {got:?} vs {want:?}"
                );
            }
            // Every logged action (the first line of an episode is the reset: null).
            let received = reference["action"].as_array().unwrap();
            let mut k = 0;
            for rec in received.iter().skip(1) {
                if rec.is_null() {
                    assert!(sent[k].is_empty(), "{kind}: a reset where a step was sent");
                    k += 1;
                    continue;
                }
                let got: Vec<f32> = match rec {
                    serde_json::Value::Array(v) => v.iter().map(|x| x.as_f64().unwrap() as f32).collect(),
                    x => vec![x.as_f64().unwrap() as f32],
                };
                assert_eq!(got, sent[k], "{kind}/{action}: action {k} reached the env changed");
                k += 1;
            }
            assert_eq!(k, sent.len());
            if kind == "Image" {
                let Space::Box { high, .. } = env.observation_space() else {
                    panic!("flattened to a box")
                };
                assert!(high[4..].iter().all(|&h| h == 1.0), "image bounds scaled to [0, 1]");
            }
        }
    }
}

#[test]
fn gym_unsupported_spaces_are_one_line_errors_naming_the_space() {
    if venv_python("gym_unsupported_spaces").is_none() {
        return;
    }
    python_path();
    configure(&params(""));
    let err = make_env("gym:SoapText-v0").unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, EnvError::Gym { .. }), "{msg}");
    assert!(
        msg.contains("Text(") && msg.contains("gym:SoapText-v0") && !msg.contains('\n'),
        "{msg}"
    );
    configure(&params("action = \"box\""));
    assert!(make_env("gym:SoapSpaces-Box-v0").is_ok());
    let err = make_env("gym:NoSuchSoapEnv-v0").unwrap_err().to_string();
    assert!(err.contains("NoSuchSoapEnv") && !err.contains('\n'), "{err}");
}
