//! End-to-end throughput of the distributed learner.
//!
//! For every env × actors × mode × transport it runs
//! `learner --listen 127.0.0.1:0 --local-actors N --actor-envs 8 --set ppo.n_envs=8N` (with
//! `--no-shm` for gRPC, where the local actors then stream over loopback gRPC) for a fixed step
//! budget and reports the learner's trained env steps / wall (its `summary.json`). Each
//! (env, N) row also runs the in-process baseline (`learner` without `--listen`, same n_envs)
//! in the same invocation, so the ratio compares like with like under the same machine load.
//! Async runs poll `learner status --json` every second; the last reply gives the stale
//! fraction (chunks dropped for lag / chunks admitted) and the mean policy lag.
//!
//! ```text
//! cargo build --release --bins && target/release/cluster_bench [--steps 100000] [--algo soap]
//!     [--envs corridor-l20,CartPole-v1] [--actors 1,2,4] [--modes sync,async]
//!     [--transports shm,grpc] [--out runs/bench-cluster]
//! ```
//!
//! `--help` lists the flags (clap).
//!
//! A learner that has not exited 12 s after its last update is killed and its figure taken from
//! the last `progress.csv` row instead (marked `*`).
use anyhow::{ensure, Context, Result};
use clap::Parser;
use serde::Deserialize;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What to run: every env × actors × mode × transport, plus the in-process baseline per
/// (env, actors).
#[derive(Debug, Parser)]
#[command(
    name = "cluster_bench",
    about = "End-to-end env steps/s of learner + local actors vs in-process"
)]
struct Args {
    /// Env steps per run.
    #[arg(long, default_value_t = 100_000)]
    steps: u64,
    /// Algorithm of every run.
    #[arg(long, default_value = "soap")]
    algo: String,
    /// Envs, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "corridor-l20,CartPole-v1")]
    envs: Vec<String>,
    /// Actor counts (8 envs each), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,4",
          value_parser = clap::value_parser!(u16).range(1..=64))]
    actors: Vec<u16>,
    /// Modes, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "sync,async", value_parser = ["sync", "async"])]
    modes: Vec<String>,
    /// Transports, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "shm,grpc", value_parser = ["shm", "grpc"])]
    transports: Vec<String>,
    /// Output directory (run dirs, logs, table.md); default `<workspace>/runs/bench-cluster`.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Where the learner and actor binaries are; default `<workspace>/target/release`.
    #[arg(long, value_name = "DIR", env = "SOAP_BIN_DIR")]
    bin_dir: Option<PathBuf>,
}

/// The settings with the workspace defaults filled in.
struct Bench {
    steps: u64,
    algo: String,
    out: PathBuf,
    bin_dir: PathBuf,
}

/// One measured run.
struct Row {
    env: String,
    actors: usize,
    mode: String,
    transport: String,
    env_steps: u64,
    wall_s: f64,
    sps: f64,
    /// The learner did not exit by itself; figures from progress.csv.
    hung: bool,
    stale_frac: Option<f64>,
    mean_lag: Option<f64>,
    load: f64,
}

fn loadavg() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse().ok())
        .unwrap_or(f64::NAN)
}

fn read_json(path: &Path) -> Option<Value> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// The progress.csv columns the bench reads (the file has more; serde skips them).
#[derive(Debug, Deserialize)]
struct ProgressRow {
    env_steps: u64,
    sps: f64,
}

/// Last row of progress.csv: (env_steps, sps); None before the first row (or while the learner
/// is half-way through writing it).
fn last_progress(run_dir: &Path) -> Option<(u64, f64)> {
    let last = soap_tests::progress_rows::<ProgressRow>(run_dir).pop()?;
    Some((last.env_steps, last.sps))
}

fn learner_cmd(a: &Bench, env: &str, n_envs: usize, run_dir: &Path) -> Command {
    let mut cmd = Command::new(a.bin_dir.join("learner"));
    cmd.args([
        "--env",
        env,
        "--algo",
        &a.algo,
        "--seed",
        "1",
        "--quiet",
        "--total-steps",
        &a.steps.to_string(),
    ])
    .args(["--set", &format!("ppo.n_envs={n_envs}"), "--checkpoint-every", "0"])
    .arg("--run-dir")
    .arg(run_dir)
    .env("RAYON_NUM_THREADS", "1")
    .stdin(Stdio::null());
    cmd
}

/// Waits for `child`, polling status (async runs) and killing it if it hangs after its last
/// update; returns (summary or progress figures, hung, last status).
fn supervise(a: &Bench, mut child: Child, run_dir: &Path, poll_status: bool) -> (u64, f64, f64, bool, Option<Value>) {
    let started = Instant::now();
    let mut last_status: Option<Value> = None;
    let mut done_at: Option<Instant> = None;
    let mut last_poll = Instant::now();
    let exited = loop {
        if let Ok(Some(_)) = child.try_wait() {
            break true;
        }
        if done_at.is_none() && last_progress(run_dir).is_some_and(|(s, _)| s >= a.steps) {
            done_at = Some(Instant::now());
        }
        if done_at.is_some_and(|t| t.elapsed() > Duration::from_secs(12))
            || started.elapsed() > Duration::from_secs(600)
        {
            let _ = child.kill();
            let _ = child.wait();
            break false;
        }
        if poll_status && done_at.is_none() && last_poll.elapsed() > Duration::from_secs(1) {
            last_poll = Instant::now();
            if let Ok(addr) = std::fs::read_to_string(run_dir.join("listen.addr")) {
                let out = Command::new(a.bin_dir.join("learner"))
                    .args(["status", "--connect", &format!("http://{}", addr.trim()), "--json"])
                    .stderr(Stdio::null())
                    .output();
                if let Some(v) = out
                    .ok()
                    .filter(|o| o.status.success())
                    .and_then(|o| serde_json::from_slice::<Value>(&o.stdout).ok())
                {
                    last_status = Some(v);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    match read_json(&run_dir.join("summary.json")).filter(|_| exited) {
        Some(s) => {
            let steps = s["env_steps"].as_u64().unwrap_or(0);
            let wall = s["wall_s"].as_f64().unwrap_or(f64::NAN);
            (steps, wall, steps as f64 / wall, false, last_status)
        }
        None => {
            let (steps, sps) = last_progress(run_dir).unwrap_or((0, f64::NAN));
            (steps, steps as f64 / sps, sps, true, last_status)
        }
    }
}

fn run_one(a: &Bench, env: &str, n: usize, mode: &str, transport: &str) -> Result<Row> {
    let tag = format!("{env}-{mode}-{transport}-a{n}");
    let run_dir = a.out.join(&tag);
    let _ = std::fs::remove_dir_all(&run_dir);
    std::fs::create_dir_all(&run_dir).with_context(|| format!("cannot create {}", run_dir.display()))?;
    let load = loadavg();
    let log_path = a.out.join(format!("{tag}.log"));
    let log = std::fs::File::create(&log_path).with_context(|| format!("cannot create {}", log_path.display()))?;
    let mut cmd = learner_cmd(a, env, 8 * n, &run_dir);
    if mode != "local" {
        cmd.args([
            "--listen",
            "127.0.0.1:0",
            "--local-actors",
            &n.to_string(),
            "--actor-envs",
            "8",
            &format!("--{mode}"),
        ]);
        if transport == "grpc" {
            cmd.arg("--no-shm");
        }
    }
    let child = cmd
        .stdout(log.try_clone().context("cannot share the log file")?)
        .stderr(log)
        .spawn()
        .with_context(|| format!("cannot start {}", a.bin_dir.join("learner").display()))?;
    let (env_steps, wall_s, sps, hung, status) = supervise(a, child, &run_dir, mode == "async");
    let (stale_frac, mean_lag) = match &status {
        Some(s) => {
            let stale = s["stale_chunks"].as_f64().unwrap_or(0.0);
            let admitted: f64 = s["actors"]
                .as_array()
                .map(|v| v.iter().filter_map(|r| r["chunks"].as_f64()).sum())
                .unwrap_or(0.0);
            (Some(stale / admitted.max(1.0)), s["mean_policy_lag"].as_f64())
        }
        None => (None, None),
    };
    Ok(Row {
        env: env.into(),
        actors: n,
        mode: mode.into(),
        transport: transport.into(),
        env_steps,
        wall_s,
        sps,
        hung,
        stale_frac,
        mean_lag,
        load,
    })
}

fn main() -> Result<()> {
    soap_train::logging::init();
    let args = Args::parse();
    let root = soap_tests::workspace_root();
    let a = Bench {
        steps: args.steps,
        algo: args.algo.clone(),
        out: args.out.clone().unwrap_or_else(|| root.join("runs/bench-cluster")),
        bin_dir: args.bin_dir.clone().unwrap_or_else(|| root.join("target/release")),
    };
    std::fs::create_dir_all(&a.out).with_context(|| format!("cannot create {}", a.out.display()))?;
    for b in ["learner", "actor"] {
        let path = a.bin_dir.join(b);
        ensure!(
            path.exists(),
            "{} missing: cargo build --release --bins",
            path.display()
        );
    }
    let t0 = Instant::now();
    println!(
        "cluster_bench: {} {} steps per run, {} cores, load {:.2} at start",
        a.algo,
        a.steps,
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        loadavg()
    );
    let mut rows = Vec::new();
    for env in &args.envs {
        for &n in &args.actors {
            let n = usize::from(n);
            let base = run_one(&a, env, n, "local", "-")?;
            tracing::info!("{env} n_envs={} in-process: {:.0} steps/s", 8 * n, base.sps);
            for mode in &args.modes {
                for transport in &args.transports {
                    let r = run_one(&a, env, n, mode, transport)?;
                    tracing::info!(
                        "{env} {n}x8 {mode} {transport}: {:.0} steps/s{}",
                        r.sps,
                        if r.hung { " (hung at exit)" } else { "" }
                    );
                    rows.push((r, base.sps));
                }
            }
            rows.push((base, f64::NAN));
        }
    }
    let table = render(&rows);
    println!("{table}");
    println!(
        "total {:.0} s; load {:.2} at end. * = learner did not exit by itself (killed; sps from progress.csv).",
        t0.elapsed().as_secs_f64(),
        loadavg()
    );
    let table_path = a.out.join("table.md");
    std::fs::write(&table_path, &table).with_context(|| format!("cannot write {}", table_path.display()))
}

fn render(rows: &[(Row, f64)]) -> String {
    let mut s = String::from(
        "| env | actors×envs | mode | transport | env steps | wall s | steps/s | vs in-process | stale frac | mean lag | load1 |\n\
         |---|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let opt = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |x| format!("{x:.p$}"));
    for (r, base) in rows {
        let (mode, transport) = if r.mode == "local" {
            ("in-process", "-")
        } else {
            (r.mode.as_str(), r.transport.as_str())
        };
        s += &format!(
            "| {} | {}×8 | {} | {} | {} | {:.1} | {:.0}{} | {} | {} | {} | {:.2} |\n",
            r.env,
            r.actors,
            mode,
            transport,
            r.env_steps,
            r.wall_s,
            r.sps,
            if r.hung { "*" } else { "" },
            if base.is_nan() {
                "1.00".into()
            } else {
                format!("{:.2}", r.sps / base)
            },
            opt(r.stale_frac, 3),
            opt(r.mean_lag, 2),
            r.load
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn args_parse_lists_and_refuse_unknown_values() {
        let a = Args::try_parse_from([
            "cluster_bench",
            "--steps",
            "5000",
            "--actors",
            "1,4",
            "--modes",
            "async",
        ])
        .unwrap();
        assert_eq!(
            (a.steps, a.actors, a.modes),
            (5000, vec![1, 4], vec!["async".to_string()])
        );
        assert_eq!(a.transports, ["shm", "grpc"]);
        assert!(Args::try_parse_from(["cluster_bench", "--modes", "sometimes"]).is_err());
        assert!(Args::try_parse_from(["cluster_bench", "--actors", "0"]).is_err());
        assert!(Args::try_parse_from(["cluster_bench", "--stepz", "1"]).is_err());
    }

    #[test]
    fn last_progress_reads_the_last_complete_row_by_column_name() {
        let dir = soap_tests::scratch_dir("bench-progress");
        assert_eq!(last_progress(&dir), None, "no file yet");
        std::fs::write(
            dir.join("progress.csv"),
            "updates,env_steps,ep_return_mean,sps\n1,512,,900.5\n2,1024,-3.5,950.25\n3,15",
        )
        .unwrap();
        // The half-written last line (a learner mid-write) is not a row.
        assert_eq!(last_progress(&dir), Some((1024, 950.25)));
    }
}
