//! Processes on loopback for the distributed tests: a learner serving on a free port, actors
//! connected to it, their status, and their cleanup (every child is killed when dropped, so a
//! failing test leaves nothing running).
use crate::bin;
use serde_json::Value;
use std::collections::HashMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A child process killed (SIGKILL) and reaped on drop.
pub struct Proc {
    /// The child.
    pub child: Child,
}

impl Proc {
    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// `kill -9`.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Sends a signal by name (e.g. "TERM").
    pub fn signal(&self, name: &str) {
        let ok = Command::new("kill")
            .args([&format!("-{name}"), &self.pid().to_string()])
            .status()
            .expect("run kill");
        assert!(ok.success(), "kill -{name} failed");
    }

    /// SIGTERM, then its exit code within 20 s (None if still running).
    pub fn stop(&mut self) -> Option<i32> {
        self.signal("TERM");
        self.wait_exit(Duration::from_secs(20))
    }

    /// Waits up to `timeout` for the process to exit; its exit code, or None if still running.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status.code().unwrap_or(-1));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Starts `learner --listen ADDR --run-dir DIR ARGS...` and waits for it to serve; returns the
/// process and its URL. `addr` may have port 0.
pub fn start_learner(run_dir: &Path, addr: &str, args: &[&str]) -> (Proc, String) {
    let _ = std::fs::remove_file(run_dir.join("listen.addr"));
    let log = std::fs::File::create(run_dir.with_extension("learner.log")).expect("learner log");
    let child = Command::new(bin("learner"))
        .args([
            "--listen",
            addr,
            "--run-dir",
            run_dir.to_str().expect("utf-8 path"),
            "--quiet",
        ])
        .args(args)
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("spawn learner");
    let mut proc = Proc { child };
    let file = run_dir.join("listen.addr");
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        if let Ok(a) = std::fs::read_to_string(&file) {
            if !a.is_empty() {
                return (proc, format!("http://{a}"));
            }
        }
        if let Some(code) = proc.wait_exit(Duration::from_millis(50)) {
            panic!(
                "learner exited with {code} before serving; see {}",
                run_dir.with_extension("learner.log").display()
            );
        }
        assert!(Instant::now() < deadline, "learner did not start serving within 30 s");
    }
}

/// Starts `actor --connect URL ARGS...`.
pub fn start_actor(url: &str, args: &[&str]) -> Proc {
    let child = Command::new(bin("actor"))
        .args(["--connect", url])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn actor");
    Proc { child }
}

/// `learner status --connect URL --json`, parsed; None while the learner is unreachable.
pub fn status(url: &str) -> Option<Value> {
    let out = Command::new(bin("learner"))
        .args(["status", "--connect", url, "--json"])
        .output()
        .expect("run status");
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).expect("status --json prints JSON"))
}

/// Polls `cond` every 100 ms until it holds, failing the test with `what` after `timeout`.
pub fn wait_until(timeout: Duration, what: &str, cond: impl FnMut() -> bool) {
    poll_until(timeout, Duration::from_millis(100), what, cond);
}

/// Polls `cond` every `period` until it holds, failing the test with `what` after `timeout`.
/// For states that last only a fraction of a second on a fast machine.
pub fn poll_until(timeout: Duration, period: Duration, what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !cond() {
        assert!(
            Instant::now() < deadline,
            "timed out after {timeout:?} waiting for {what}"
        );
        std::thread::sleep(period);
    }
}

/// Waits for the learner to finish by itself and asserts it exited cleanly.
pub fn wait_finished(learner: &mut Proc, timeout: Duration, run_dir: &Path) {
    match learner.wait_exit(timeout) {
        Some(0) => {}
        Some(code) => panic!(
            "learner exited with {code}; see {}",
            run_dir.with_extension("learner.log").display()
        ),
        None => panic!("learner still running after {timeout:?}"),
    }
}

/// The parameters of `RUN_DIR/checkpoint/model.safetensors`, flattened, by name.
pub fn params(run_dir: &Path) -> HashMap<String, Vec<f32>> {
    use soap_common::candle_core::{safetensors, Device};
    let tensors =
        safetensors::load(run_dir.join("checkpoint").join("model.safetensors"), &Device::Cpu).expect("load params");
    tensors
        .into_iter()
        .map(|(k, t)| (k, t.flatten_all().and_then(|t| t.to_vec1::<f32>()).expect("f32 params")))
        .collect()
}

/// Largest |a − b| over all parameters, asserting the same names and shapes.
pub fn max_param_diff(a: &HashMap<String, Vec<f32>>, b: &HashMap<String, Vec<f32>>) -> f32 {
    assert_eq!(a.len(), b.len(), "parameter sets differ");
    let mut worst = 0.0f32;
    for (name, va) in a {
        let vb = b.get(name).unwrap_or_else(|| panic!("{name} missing"));
        assert_eq!(va.len(), vb.len(), "{name} shape differs");
        for (x, y) in va.iter().zip(vb) {
            worst = worst.max((x - y).abs());
        }
    }
    worst
}
