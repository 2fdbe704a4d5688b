//! Helpers for the black-box tests: find the release binaries, run them in scratch run dirs.
//!
//! The binaries are built by `make test` (`cargo build --release --bins`) before the suite runs;
//! `SOAP_BIN_DIR` points elsewhere when they live in another target dir.
pub mod cluster;
pub mod sweep;
pub mod wire;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root (this crate lives in `tests/`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// Path of a workspace binary, failing the test with a hint when it has not been built.
pub fn bin(name: &str) -> PathBuf {
    let dir = std::env::var_os("SOAP_BIN_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target").join("release"));
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} not found: build it first with `cargo build --release --bins` (make test does)",
        path.display()
    );
    path
}

/// A fresh, empty directory under the system temp dir, unique per test and process.
pub fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("soap-tests-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// Runs `learner` with `args`, single-threaded as in production.
pub fn learner(args: &[&str]) -> Output {
    Command::new(bin("learner"))
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .output()
        .expect("spawn learner")
}

/// `--env corridor-l3 --algo soap` followed by `extra`: the small memory task most black-box
/// tests run, so each test spells out only the flags it is about.
pub fn corridor_l3_soap<'a>(extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["--env", "corridor-l3", "--algo", "soap"];
    args.extend_from_slice(extra);
    args
}

/// Trains to the end with `learner ARGS --run-dir DIR --quiet`, failing the test with the
/// learner's stderr when it does not exit 0.
pub fn train(dir: &Path, args: &[&str]) -> Output {
    let run_dir = dir.to_str().expect("UTF-8 run dir");
    let mut all = args.to_vec();
    all.extend_from_slice(&["--run-dir", run_dir, "--quiet"]);
    let out = learner(&all);
    assert!(
        out.status.success(),
        "learner failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Reads and parses `dir/summary.json`.
pub fn summary(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&text).expect("summary.json is JSON")
}

/// `dir/progress.csv` as column → values, one per update (every column is numeric; NaN before
/// the first episode).
pub fn progress_columns(dir: &Path) -> HashMap<String, Vec<f64>> {
    let mut reader = csv::Reader::from_path(dir.join("progress.csv")).expect("progress.csv");
    let header: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    let mut cols: HashMap<String, Vec<f64>> = header.iter().map(|h| (h.clone(), Vec::new())).collect();
    for rec in reader.records() {
        let rec = rec.unwrap();
        for (h, v) in header.iter().zip(rec.iter()) {
            cols.get_mut(h).unwrap().push(v.parse::<f64>().unwrap());
        }
    }
    cols
}

/// The complete rows of `dir/progress.csv`, each read by column name into `T` (the columns `T`
/// names; serde skips the rest). A last line the learner is still writing does not parse and is
/// not a row; no file reads as no rows.
pub fn progress_rows<T: serde::de::DeserializeOwned>(dir: &Path) -> Vec<T> {
    let Ok(mut reader) = csv::Reader::from_path(dir.join("progress.csv")) else {
        return Vec::new();
    };
    reader.deserialize::<T>().map_while(Result::ok).collect()
}

/// The project venv's python (`make setup` creates it), or None with a SKIP line naming what is
/// missing: the tests that need a Python reference or client say so instead of passing silently.
pub fn venv_python(what: &str) -> Option<PathBuf> {
    let python = workspace_root().join(".build").join("venv").join("bin").join("python");
    if python.exists() {
        Some(python)
    } else {
        eprintln!(
            "SKIP {what}: {} is missing (run `make setup`, which `make test` does)",
            python.display()
        );
        None
    }
}

/// A run's TensorBoard scalars by tag, `(step, value)` in the order TensorBoard's own Python
/// reader (`EventAccumulator`, `tests/gym/read_tfevents.py`) keeps them; None, with the SKIP line
/// of [`venv_python`], when the venv is missing.
pub fn tensorboard_scalars(dir: &Path) -> Option<HashMap<String, Vec<(i64, f64)>>> {
    let python = venv_python("TensorBoard's reader")?;
    let out = Command::new(&python)
        .arg(workspace_root().join("tests").join("gym").join("read_tfevents.py"))
        .arg(dir)
        .output()
        .expect("run the venv's python");
    assert!(
        out.status.success(),
        "read_tfevents.py failed (is tensorboard installed? `make py-tools`): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).expect("JSON of scalars"))
}

/// Raises this process's soft limit of open files to at least `want` (within the hard limit),
/// for tests that hold thousands of sockets; children inherit it.
pub fn raise_open_files_limit(want: u64) {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit read and write the one struct passed.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) == 0 && lim.rlim_cur < want {
            lim.rlim_cur = lim.rlim_max.min(want);
            libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
        }
    }
}
