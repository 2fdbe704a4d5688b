//! `learner sweep` and `learner plot`, black-box: a 2 × 2 × 2 grid (corridor L = 3, 10 × SOAP,
//! PPO × 2 seeds) runs to the end after being stopped midway by SIGTERM, without redoing the
//! runs that had finished; its table's cells are what the runs' summaries say (recomputed here);
//! figures are valid PNGs of the requested size with the algorithms' colours; bad specs exit 2
//! with one line.
use soap_tests::cluster::poll_until;
use soap_tests::sweep::{csv_rows, read_png, start_sweep, sweep};
use soap_tests::{corridor_l3_soap, learner, progress_rows, scratch_dir, summary, train};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

/// Long enough (a few seconds a run) that SIGTERM lands while runs are going.
const STEPS: u64 = 16_384;
const SEEDS: [u64; 2] = [1, 2];
const CELLS: [(&str, &str); 4] = [
    ("corridor-l3", "soap"),
    ("corridor-l3", "ppo"),
    ("corridor-l10", "soap"),
    ("corridor-l10", "ppo"),
];

fn spec(dir: &Path) -> PathBuf {
    let path = dir.join("grid.toml");
    std::fs::write(
        &path,
        format!(
            "envs = [\"corridor-l3\", \"corridor-l10\"]\nalgos = [\"soap\", \"ppo\"]\nseeds = [1, 2]\n\
             total_steps = {STEPS}\n[set]\n\"ppo.n_epochs\" = 4\n"
        ),
    )
    .unwrap();
    path
}

fn run_dir(out: &Path, env: &str, algo: &str, seed: u64) -> PathBuf {
    out.join("runs").join(format!("{env}-{algo}-s{seed}"))
}

fn all_runs(out: &Path) -> Vec<PathBuf> {
    CELLS
        .iter()
        .flat_map(|(env, algo)| SEEDS.iter().map(move |&s| run_dir(out, env, algo, s)))
        .collect()
}

/// The run finished its budget (its summary says so).
fn finished(dir: &Path) -> bool {
    std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|s| s["env_steps"].as_u64() >= Some(STEPS))
}

/// The one progress.csv column the stop condition reads.
#[derive(serde::Deserialize)]
struct Steps {
    env_steps: u64,
}

/// A run's progress so far: its complete progress.csv rows and the env steps of the last one.
fn progress_steps(dir: &Path) -> Option<(usize, u64)> {
    let rows = progress_rows::<Steps>(dir);
    Some((rows.len(), rows.last()?.env_steps))
}

/// What a re-run must leave untouched in a finished run: bytes and modification times.
fn snapshot(dir: &Path) -> Vec<(Vec<u8>, SystemTime)> {
    ["summary.json", "progress.csv", "learner.log", "checkpoint/state.json"]
        .iter()
        .map(|f| {
            let p = dir.join(f);
            (
                std::fs::read(&p).unwrap(),
                std::fs::metadata(&p).unwrap().modified().unwrap(),
            )
        })
        .collect()
}

#[test]
fn a_sweep_stopped_midway_continues_without_redoing_finished_runs_and_tables_its_summaries() {
    let dir = scratch_dir("sweep-grid");
    let spec = spec(&dir);
    let out = dir.join("out");

    // Stop the sweep by SIGTERM once two runs have finished and another is training with at
    // least half its budget left, so that the signal lands before that run ends even where a
    // run takes half a second (polled every 20 ms: the window lasts several polls there).
    let mut first = start_sweep(&spec, &out, &["--jobs", "2"]);
    let training =
        |d: &PathBuf| !finished(d) && progress_steps(d).is_some_and(|(rows, steps)| rows >= 2 && steps <= STEPS / 2);
    poll_until(
        Duration::from_secs(60),
        Duration::from_millis(20),
        "two finished runs and one in its first half",
        || {
            let runs = all_runs(&out);
            runs.iter().filter(|d| finished(d)).count() >= 2 && runs.iter().any(training)
        },
    );
    first.signal("TERM");
    let code = first.wait_exit(Duration::from_secs(60));
    let done_before: Vec<PathBuf> = all_runs(&out).into_iter().filter(|d| finished(d)).collect();
    assert!(
        done_before.len() < 8,
        "the sweep was stopped before the end (make STEPS larger if this machine is fast)"
    );
    assert_eq!(code, Some(130), "a sweep stopped by a signal exits 130");
    let stopped: Vec<(PathBuf, String)> = all_runs(&out)
        .into_iter()
        .filter(|d| !finished(d) && d.join("checkpoint").exists())
        .map(|d| {
            let rows = std::fs::read_to_string(d.join("progress.csv")).unwrap();
            (d, rows)
        })
        .collect();
    assert!(!stopped.is_empty(), "a run stopped by the SIGTERM holds a checkpoint");
    let before: Vec<_> = done_before.iter().map(|d| snapshot(d)).collect();

    let second = sweep(&spec, &out, &["--jobs", "2"]);
    assert!(
        second.status.success(),
        "the re-run finishes: {}",
        String::from_utf8_lossy(&second.stderr)
    );
    assert!(all_runs(&out).iter().all(|d| finished(d)), "every run finished");
    for (d, b) in done_before.iter().zip(&before) {
        assert!(snapshot(d) == *b, "{} was redone by the re-run", d.display());
    }
    for (d, rows) in &stopped {
        let now = std::fs::read_to_string(d.join("progress.csv")).unwrap();
        assert!(
            now.starts_with(rows.as_str()) && now.len() > rows.len(),
            "{} was continued from its checkpoint, not restarted",
            d.display()
        );
    }

    // The table, recomputed from the summaries.
    let rows = csv_rows(&out.join("table.csv"));
    assert_eq!(rows.len(), 4, "one row per cell");
    let paper = [(0.99, 8000), (-0.04, 8000), (0.93, 40000), (0.04, 40000)];
    for (((env, algo), row), (paper_return, paper_steps)) in CELLS.iter().zip(&rows).zip(paper) {
        assert_eq!((row["env"].as_str(), row["algo"].as_str()), (*env, *algo));
        assert_eq!(row["steps"], STEPS.to_string());
        let returns: Vec<f64> = SEEDS
            .iter()
            .map(|&s| {
                summary(&run_dir(&out, env, algo, s))["final_return_mean"]
                    .as_f64()
                    .unwrap()
            })
            .collect();
        for (&s, r) in SEEDS.iter().zip(&returns) {
            let cell: f64 = row[&format!("s{s}")].parse().unwrap();
            assert_eq!(cell, *r, "{env} {algo} seed {s}");
        }
        let mean = returns.iter().sum::<f64>() / 2.0;
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / 2.0).sqrt();
        assert!((row["mean"].parse::<f64>().unwrap() - mean).abs() < 1e-12);
        assert!((row["std"].parse::<f64>().unwrap() - std).abs() < 1e-12);
        let successes = returns.iter().filter(|&&r| r >= 0.8).count();
        assert_eq!(row["successes"], successes.to_string(), "{env} {algo}: runs at >= 0.8");
        assert_eq!(row["seeds"], "2");
        assert_eq!(row["paper"].parse::<f64>().unwrap(), paper_return);
        assert_eq!(row["paper_steps"], paper_steps.to_string());
    }
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(md.contains("| env | algo | steps | s1 | s2 | mean ± std | success | paper | wall s |"));
    assert_eq!(md.lines().filter(|l| l.starts_with("| corridor-l")).count(), 4);
    assert!(
        md.contains("(at 8000 steps)"),
        "the paper's budget is shown where ours differs"
    );

    for env in ["corridor-l3", "corridor-l10"] {
        let png = read_png(&out.join(format!("{env}.png")));
        assert_eq!((png.width, png.height), (1000, 620));
        assert!(png.count_near([31, 119, 180], 8) > 200, "{env}: SOAP's blue curve");
        assert!(png.count_near([44, 160, 44], 8) > 200, "{env}: PPO's green curve");
    }
}

#[test]
fn learner_plot_draws_a_png_of_the_requested_size_with_and_without_a_font() {
    let dir = scratch_dir("sweep-plot");
    let runs: Vec<PathBuf> = ["soap-1", "soap-2", "ppo-1"].iter().map(|n| dir.join(n)).collect();
    for (run, (algo, seed)) in runs.iter().zip([("soap", "1"), ("soap", "2"), ("ppo", "1")]) {
        let mut args = corridor_l3_soap(&["--total-steps", "2048", "--seed", seed]);
        args[3] = algo;
        train(run, &args);
    }
    let plot = |out: &Path, font: Option<&str>| {
        let mut cmd = std::process::Command::new(soap_tests::bin("learner"));
        cmd.arg("plot").args(&runs).arg("--out").arg(out);
        cmd.args(["--width", "640", "--height", "400"]);
        if let Some(f) = font {
            cmd.env("SOAP_PLOT_FONT", f);
        }
        let o = cmd.output().unwrap();
        assert!(
            o.status.success(),
            "learner plot: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        (read_png(out), String::from_utf8_lossy(&o.stderr).to_string())
    };
    let (with_text, _) = plot(&dir.join("figs/curves.png"), None);
    assert_eq!((with_text.width, with_text.height), (640, 400));
    assert!(with_text.count_near([31, 119, 180], 8) > 100, "SOAP's blue curve");
    assert!(with_text.count_near([44, 160, 44], 8) > 100, "PPO's green curve");

    let (no_text, stderr) = plot(&dir.join("bare.png"), Some("/nonexistent/font.ttf"));
    assert_eq!((no_text.width, no_text.height), (640, 400));
    assert!(
        stderr.contains("without text"),
        "a warning says the text is missing: {stderr}"
    );
    assert!(
        no_text.count_near([31, 119, 180], 8) > 100,
        "the curves are drawn without a font"
    );
    let dark = |img: &soap_tests::sweep::Image| img.count_near([0, 0, 0], 60);
    assert!(
        dark(&with_text) > dark(&no_text) + 200,
        "the title, labels and legend are drawn with the font ({} vs {} dark pixels)",
        dark(&with_text),
        dark(&no_text)
    );

    let o = learner(&[
        "plot",
        dir.to_str().unwrap(),
        "--out",
        dir.join("x.png").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "a directory that is not a run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("not a run directory"), "{err}");
}

#[test]
fn bad_specs_exit_2_with_one_line_before_any_run_starts() {
    let dir = scratch_dir("sweep-bad");
    let base = "envs = [\"corridor-l3\"]\nalgos = [\"soap\"]\nseeds = [1]\n";
    let cases = [
        ("envs = [\"corridor-l3\"\n", "malformed", "toml"),
        (
            "envs = [\"corridor-l3\"]\nalgos = [\"soap\"]\n",
            "missing field `seeds`",
            "missing",
        ),
        (
            "envs = [\"nowhere-v9\"]\nalgos = [\"soap\"]\nseeds = [1]\n",
            "nowhere-v9",
            "env",
        ),
        (
            "envs = [\"corridor-l3\"]\nalgos = [\"sarsa\"]\nseeds = [1]\n",
            "sarsa",
            "algo",
        ),
        (
            &format!("{base}[grid]\n\"ppo.n_epoch\" = [4, 10]\n") as &str,
            "n_epoch",
            "key",
        ),
        (
            &format!("{base}[grid]\n\"ppo.n_epochs\" = 4\n"),
            "must be a list",
            "scalar",
        ),
        (
            &format!("{base}[set]\n\"ppo.n_epochs\" = \"many\"\n"),
            "expected usize",
            "value",
        ),
        (&format!("{base}[set]\nseed = 3\n"), "axis of the sweep", "axis"),
        (
            "envs = [\"corridor-l3\"]\nalgos = [\"soap\"]\nseeds = []\n",
            "seeds is empty",
            "empty",
        ),
    ];
    for (text, needle, tag) in cases {
        let spec = dir.join(format!("{tag}.toml"));
        std::fs::write(&spec, text).unwrap();
        let out = dir.join(format!("out-{tag}"));
        let o = sweep(&spec, &out, &[]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{tag}: {err}");
        let lines: Vec<&str> = err.trim().lines().collect();
        assert_eq!(lines.len(), 1, "{tag}: one line: {err}");
        assert!(
            lines[0].starts_with("error: ") && lines[0].contains(needle),
            "{tag}: {err}"
        );
        assert!(
            lines[0].contains(&format!("{tag}.toml")),
            "{tag}: names the file: {err}"
        );
        assert!(!out.join("runs").exists(), "{tag}: no run was started");
    }
    let o = sweep(&dir.join("absent.toml"), &dir.join("out"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read"));
}

#[test]
fn a_failing_run_is_reported_with_its_exit_code_and_log_while_the_others_finish() {
    let dir = scratch_dir("sweep-fail");
    let spec = dir.join("two.toml");
    std::fs::write(
        &spec,
        "envs = [\"corridor-l3\"]\nalgos = [\"soap\"]\nseeds = [1, 2]\ntotal_steps = 1024\n",
    )
    .unwrap();
    let out = dir.join("out");
    // Seed 1's dir holds the planned config and an unreadable checkpoint: the sweep resumes it
    // and the child fails.
    let broken = run_dir(&out, "corridor-l3", "soap", 1);
    std::fs::create_dir_all(broken.join("checkpoint")).unwrap();
    std::fs::write(broken.join("checkpoint/state.json"), "not json").unwrap();
    let config = learner(&corridor_l3_soap(&[
        "--seed",
        "1",
        "--total-steps",
        "1024",
        "--print-config",
    ]));
    assert!(config.status.success());
    std::fs::write(broken.join("config.toml"), &config.stdout).unwrap();
    // Seed 2's dir holds another config: never overwritten, reported.
    let other = run_dir(&out, "corridor-l3", "soap", 2);
    std::fs::create_dir_all(&other).unwrap();
    let config = learner(&corridor_l3_soap(&[
        "--seed",
        "2",
        "--total-steps",
        "2048",
        "--print-config",
    ]));
    std::fs::write(other.join("config.toml"), &config.stdout).unwrap();

    let o = sweep(&spec, &out, &["--jobs", "2"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "a failed run fails the sweep: {err}");
    let log = broken.join("learner.log");
    assert!(
        err.contains(&format!(
            "error: run corridor-l3-soap-s1 failed: exit code 2; log: {}",
            log.display()
        )),
        "{err}"
    );
    assert!(
        std::fs::read_to_string(&log).unwrap().contains("error:"),
        "the child's error is in its log"
    );
    assert!(
        err.contains("error: run corridor-l3-soap-s2 failed:") && err.contains("another config"),
        "{err}"
    );
    assert!(
        !other.join("progress.csv").exists(),
        "the other config's dir is left alone"
    );

    // With the conflicting dir moved away, the same sweep trains seed 2 while seed 1 still fails.
    std::fs::remove_dir_all(&other).unwrap();
    let o = sweep(&spec, &out, &["--jobs", "2"]);
    assert_eq!(o.status.code(), Some(1));
    assert_eq!(summary(&other)["env_steps"], 1024, "the healthy run finished");
    let rows = csv_rows(&out.join("table.csv"));
    assert_eq!(
        (rows[0]["s1"].as_str(), rows[0]["seeds"].as_str()),
        ("", "1"),
        "the failed seed is blank"
    );
}
