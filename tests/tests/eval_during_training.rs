//! Evaluation during training (`--eval-every`, ARCHITECTURE.md, "Evaluation during training"):
//! eval.csv's rows at the first update boundary at or past each multiple, TensorBoard's
//! `eval/*`, the best checkpoint that `learner eval` replays exactly, training untouched, the
//! same in distributed runs and across a resume, and `learner plot --eval`.
use soap_tests::cluster::{start_learner, wait_finished};
use soap_tests::sweep::{csv_rows, read_png};
use soap_tests::{bin, corridor_l3_soap, learner, scratch_dir, tensorboard_scalars, train};
use std::collections::HashMap;
use std::path::Path;
use std::time::Duration;

/// corridor-l3 SOAP (one env, 64-step rollouts: 32 updates), evaluated every 500 env steps
/// with 3 episodes: evaluations at the boundaries 512, 1024, 1536 and 2048.
const RUN: [&str; 4] = ["--total-steps", "2048", "--seed", "1"];
const EVAL: [&str; 4] = ["--eval-every", "500", "--eval-episodes", "3"];
const EVAL_STEPS: [u64; 4] = [512, 1024, 1536, 2048];
/// The evaluation env's seed: the run's seed 1 plus 1 000 003.
const EVAL_SEED: &str = "1000004";

/// The evaluated corridor run's flags, then `extra`.
fn with_eval<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = corridor_l3_soap(&RUN);
    args.extend_from_slice(&EVAL);
    args.extend_from_slice(extra);
    args
}

fn eval_rows(dir: &Path) -> Vec<HashMap<String, String>> {
    csv_rows(&dir.join("eval.csv"))
}

fn column<T: std::str::FromStr>(rows: &[HashMap<String, String>], name: &str) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    rows.iter().map(|r| r[name].parse::<T>().unwrap()).collect()
}

/// The rows without their wall-clock columns, which legitimately differ between runs.
fn without_times(rows: &[HashMap<String, String>]) -> Vec<Vec<String>> {
    let keep: Vec<&str> = (soap_train::evaluation::HEADER.into_iter())
        .filter(|c| !["wall_s", "eval_s"].contains(c))
        .collect();
    rows.iter()
        .map(|r| keep.iter().map(|k| r[*k].clone()).collect())
        .collect()
}

fn model_bytes(run_dir: &Path) -> Vec<u8> {
    std::fs::read(run_dir.join("checkpoint").join("model.safetensors")).unwrap()
}

#[test]
fn an_in_process_run_writes_its_evaluations_and_the_best_checkpoint_replays_exactly() {
    let dir = scratch_dir("evaldt-inproc");
    train(&dir, &with_eval(&[]));
    let rows = eval_rows(&dir);
    assert_eq!(column::<u64>(&rows, "env_steps"), EVAL_STEPS, "{rows:?}");
    assert_eq!(column::<u64>(&rows, "updates"), [8, 16, 24, 32]);
    assert_eq!(column::<u64>(&rows, "episodes"), [3; 4]);
    for r in &rows {
        let returns: Vec<f64> = r["returns"].split(' ').map(|x| x.parse().unwrap()).collect();
        assert_eq!(returns.len(), 3, "{r:?}");
        let mean = returns.iter().sum::<f64>() / 3.0;
        assert_eq!(r["mean_reward"].parse::<f64>().unwrap(), mean, "{r:?}");
    }

    if let Some(scalars) = tensorboard_scalars(&dir) {
        for (tag, col) in [
            ("eval/mean_reward", "mean_reward"),
            ("eval/mean_ep_length", "mean_ep_length"),
        ] {
            let got = scalars
                .get(tag)
                .unwrap_or_else(|| panic!("{tag} missing: {:?}", scalars.keys()));
            let want: Vec<(i64, f64)> = rows
                .iter()
                .map(|r| {
                    (
                        r["env_steps"].parse().unwrap(),
                        r[col].parse::<f64>().unwrap() as f32 as f64,
                    )
                })
                .collect();
            assert_eq!(got, &want, "{tag}: one scalar per evaluation at its env steps");
        }
    }

    assert_best_replays(&dir, "3");
}

/// `best/` holds the first evaluation with the highest mean reward, and `learner eval` with the
/// evaluation seed replays that row's episodes exactly (`episodes` of them).
fn assert_best_replays(dir: &Path, episodes: &str) {
    let rows = eval_rows(dir);
    let means: Vec<f64> = column(&rows, "mean_reward");
    let best = means.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let at = means.iter().position(|&m| m == best).unwrap();
    let best_dir = dir.join("best");
    let state: serde_json::Value =
        serde_json::from_slice(&std::fs::read(best_dir.join("checkpoint").join("state.json")).unwrap()).unwrap();
    assert_eq!(
        state["env_steps"].as_u64(),
        Some(rows[at]["env_steps"].parse().unwrap()),
        "best/ is the best row's boundary"
    );
    let out = std::process::Command::new(bin("learner"))
        .args([
            "eval",
            "--run-dir",
            best_dir.to_str().unwrap(),
            "--episodes",
            episodes,
            "--seed",
            EVAL_SEED,
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(best_dir.join("eval.json")).unwrap()).unwrap();
    assert_eq!(report["return_mean"].as_f64(), Some(best), "{report} vs {rows:?}");
    let returns: Vec<String> = report["returns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap().to_string())
        .collect();
    assert_eq!(returns.join(" "), rows[at]["returns"]);
}

/// A normalised run (rl-zoo's Hopper: VecNormalize) evaluates with the boundary's statistics,
/// frozen, which best/ keeps: `learner eval` replays its row exactly.
#[cfg(feature = "mujoco")]
#[test]
fn a_normalised_run_evaluates_with_the_statistics_best_keeps() {
    let dir = scratch_dir("evaldt-hopper");
    let args = [
        "--env",
        "Hopper-v5",
        "--algo",
        "soap",
        "--seed",
        "1",
        "--total-steps",
        "2048",
        "--eval-every",
        "1024",
        "--eval-episodes",
        "2",
    ];
    train(&dir, &args);
    assert_eq!(column::<u64>(&eval_rows(&dir), "env_steps"), [1024, 2048]);
    assert_best_replays(&dir, "2");
}

#[test]
fn evaluating_changes_nothing_of_training() {
    let (with, without) = (scratch_dir("evaldt-with"), scratch_dir("evaldt-without"));
    train(&with, &with_eval(&[]));
    train(&without, &corridor_l3_soap(&RUN));
    assert!(
        model_bytes(&with) == model_bytes(&without),
        "checkpoint/model.safetensors differs with --eval-every"
    );
    assert!(!without.join("eval.csv").exists() && !without.join("best").exists());
}

#[test]
fn a_distributed_run_evaluates_too() {
    let dir = scratch_dir("evaldt-dist");
    let (mut proc, _) = start_learner(&dir, "127.0.0.1:0", &with_eval(&["--local-actors", "1"]));
    wait_finished(&mut proc, Duration::from_secs(120), &dir);
    let rows = eval_rows(&dir);
    assert_eq!(column::<u64>(&rows, "env_steps"), EVAL_STEPS, "{rows:?}");
    assert!(dir.join("best").join("checkpoint").join("model.safetensors").exists());
}

/// A resumed run appends to eval.csv what the uninterrupted run writes, and reads the best so
/// far back: with a planted best no later evaluation beats, `best/` stays as it was.
#[test]
fn a_resume_appends_its_evaluations_and_keeps_the_best_so_far() {
    let straight = scratch_dir("evaldt-straight");
    train(&straight, &with_eval(&[]));
    let split = scratch_dir("evaldt-split");
    train(&split, &with_eval(&["--stop-at", "1024"]));
    assert_eq!(column::<u64>(&eval_rows(&split), "env_steps"), [512, 1024]);
    let resume = [
        "--resume",
        split.to_str().unwrap(),
        "--eval-every",
        "500",
        "--eval-episodes",
        "3",
    ];
    train(&split, &resume);
    assert_eq!(without_times(&eval_rows(&split)), without_times(&eval_rows(&straight)));

    let planted = scratch_dir("evaldt-planted");
    train(&planted, &with_eval(&["--stop-at", "1024"]));
    let path = planted.join("eval.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let mut first: Vec<&str> = lines[1].split(',').collect();
    first[2] = "1000000";
    lines[1] = first.join(",");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let best_model = planted.join("best").join("checkpoint").join("model.safetensors");
    let before = std::fs::read(&best_model).unwrap();
    let resume = [
        "--resume",
        planted.to_str().unwrap(),
        "--eval-every",
        "500",
        "--eval-episodes",
        "3",
    ];
    train(&planted, &resume);
    let rows = eval_rows(&planted);
    assert_eq!(column::<u64>(&rows, "env_steps"), EVAL_STEPS);
    assert_eq!(
        rows[0]["mean_reward"].parse::<f64>().unwrap(),
        1e6,
        "the rows before the checkpoint are kept"
    );
    assert!(
        std::fs::read(&best_model).unwrap() == before,
        "best/ was replaced by a worse one"
    );
}

#[test]
fn learner_plot_eval_draws_the_evaluations() {
    let dir = scratch_dir("evaldt-plot");
    let run = dir.join("run");
    train(&run, &with_eval(&[]));
    let out = dir.join("eval.png");
    let o = learner(&[
        "plot",
        "--eval",
        run.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--width",
        "640",
        "--height",
        "400",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let png = read_png(&out);
    assert_eq!((png.width, png.height), (640, 400));
    assert!(png.count_near([31, 119, 180], 8) > 100, "SOAP's blue curve");

    let plain = dir.join("plain");
    train(&plain, &corridor_l3_soap(&RUN));
    let o = learner(&[
        "plot",
        "--eval",
        plain.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "a run without evaluations");
    assert!(String::from_utf8_lossy(&o.stderr).contains("eval.csv"));
}

#[test]
fn zero_or_bad_eval_episodes_are_refused_by_the_flag_parser() {
    for (flag, bad) in [
        ("--eval-episodes", "0"),
        ("--eval-episodes", "-1"),
        ("--eval-episodes", "many"),
        ("--eval-every", "-5"),
    ] {
        let arg = format!("{flag}={bad}");
        let every = if flag == "--eval-every" {
            &[][..]
        } else {
            &["--eval-every", "100"][..]
        };
        let o = learner(&corridor_l3_soap(&[every, &[arg.as_str()]].concat()));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{arg}: {err}");
        assert!(
            err.contains(&format!("invalid value '{bad}' for '{flag}")),
            "{arg}: {err}"
        );
    }
}
