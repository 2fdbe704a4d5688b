//! The one training loop's exits, through the real binary: every way out (finished, signal,
//! I/O error) closes acting, writes a checkpoint and ends the process; a checkpoint is never
//! lost to a fresh start, a crash mid-save or a bad state file.
use serde_json::Value;
use soap_tests::cluster::{start_learner, wait_until, Proc};
use soap_tests::{bin, learner, scratch_dir, summary};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const CORRIDOR: [&str; 6] = ["--env", "corridor-l3", "--algo", "soap", "--seed", "1"];

fn args<'a>(dir: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut all = vec!["--run-dir", dir.to_str().unwrap(), "--quiet"];
    all.extend_from_slice(extra);
    all
}

fn state(dir: &Path, which: &str) -> Value {
    serde_json::from_slice(&std::fs::read(dir.join(which).join("state.json")).unwrap()).unwrap()
}

fn one_line_error(out: &std::process::Output, code: i32, needle: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "stderr: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line expected: {stderr}");
    assert!(stderr.contains(needle), "stderr should name {needle:?}: {stderr}");
}

/// A fresh start must not overwrite another run's checkpoint (its first save would replace it).
#[test]
fn fresh_start_over_a_checkpoint_is_refused() {
    let dir = scratch_dir("loop-refuse");
    let mut first = CORRIDOR.to_vec();
    first.extend_from_slice(&["--total-steps", "256"]);
    assert!(learner(&args(&dir, &first)).status.success());
    let before = std::fs::read(dir.join("checkpoint/model.safetensors")).unwrap();
    let again = learner(&args(&dir, &first));
    one_line_error(&again, 2, "--resume");
    let listen = [&first[..], &["--listen", "127.0.0.1:0"]].concat();
    one_line_error(&learner(&args(&dir, &listen)), 2, "--resume");
    assert_eq!(
        std::fs::read(dir.join("checkpoint/model.safetensors")).unwrap(),
        before,
        "untouched"
    );
}

/// SIGINT stops an in-process run at a rollout boundary with a checkpoint (before the one loop
/// only distributed runs did), and the run resumes from it to the end.
#[test]
fn in_process_sigint_checkpoints_and_the_run_resumes() {
    let dir = scratch_dir("loop-sigint");
    let mut a = CORRIDOR.to_vec();
    a.extend_from_slice(&["--total-steps", "10000000", "--checkpoint-every", "0"]);
    let child = Command::new(bin("learner"))
        .args(args(&dir, &a))
        .env("RAYON_NUM_THREADS", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut proc = Proc { child };
    wait_until(Duration::from_secs(60), "a few updates", || {
        std::fs::read_to_string(dir.join("progress.csv")).is_ok_and(|t| t.lines().count() > 5)
    });
    proc.signal("INT");
    assert_eq!(
        proc.wait_exit(Duration::from_secs(20)),
        Some(0),
        "exits cleanly on SIGINT"
    );
    let saved = state(&dir, "checkpoint")["updates"].as_u64().unwrap();
    assert!(saved >= 5, "checkpoint at update {saved}");
    let total = ((saved + 3) * 64).to_string();
    let out = learner(&args(
        &dir,
        &["--resume", dir.to_str().unwrap(), "--total-steps", &total],
    ));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(summary(&dir)["updates"].as_u64().unwrap(), saved + 3);
}

/// A filesystem of `size` mounted (tmpfs) at `dir` for the life of the guard: a disk that
/// really fills. None when this process may not mount (not root), so the caller skips.
struct SmallDisk {
    dir: std::path::PathBuf,
}

impl SmallDisk {
    fn mount(dir: &Path, size: &str) -> Option<Self> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            eprintln!("not root: cannot mount a small tmpfs, the disk-full test is skipped");
            return None;
        }
        let ok = Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                &format!("size={size}"),
                "tmpfs",
                dir.to_str().unwrap(),
            ])
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "mount -t tmpfs failed as root");
        Some(Self { dir: dir.to_path_buf() })
    }

    /// Writes zeros into `dir/filler` until the filesystem is full.
    fn fill(&self) {
        use std::io::Write;
        let mut f = std::fs::File::create(self.dir.join("filler")).unwrap();
        let block = vec![0u8; 64 << 10];
        while f.write_all(&block).and_then(|()| f.sync_all()).is_ok() {}
    }

    fn free(&self) {
        std::fs::remove_file(self.dir.join("filler")).unwrap();
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.dir).status();
    }
}

/// A disk that fills after several updates, in-process and distributed: the run ends with one
/// line naming the cause (exit 1, not a hang), the local actors are stopped, the checkpoint
/// taken before the disk filled is intact, and once there is room again `--resume` finishes
/// the run with every progress row once (strictly increasing env steps).
#[test]
fn a_disk_that_fills_mid_run_ends_it_cleanly_and_loses_nothing_checkpointed() {
    for distributed in [false, true] {
        let mount = scratch_dir(&format!("loop-full-{distributed}"));
        let Some(disk) = SmallDisk::mount(&mount, "8m") else {
            return;
        };
        let dir = mount.join("run");
        let mut a = CORRIDOR.to_vec();
        a.extend_from_slice(&[
            "--total-steps",
            "400000",
            "--set",
            "ppo.n_envs=2",
            "--checkpoint-every",
            "2",
        ]);
        let log_path = mount.with_extension("learner.log");
        let mut proc = if distributed {
            a.extend_from_slice(&["--local-actors", "2"]);
            std::fs::create_dir_all(&dir).unwrap();
            start_learner(&dir, "127.0.0.1:0", &a).0
        } else {
            let child = Command::new(bin("learner"))
                .args(args(&dir, &a))
                .stdout(Stdio::null())
                .stderr(std::fs::File::create(&log_path).unwrap())
                .spawn()
                .unwrap();
            Proc { child }
        };
        wait_until(Duration::from_secs(60), "several updates and a checkpoint", || {
            dir.join("checkpoint/state.json").exists()
                && std::fs::read_to_string(dir.join("progress.csv")).is_ok_and(|p| p.lines().count() > 4)
        });
        disk.fill();
        let code = proc.wait_exit(Duration::from_secs(60));
        let log_file = if distributed {
            dir.with_extension("learner.log")
        } else {
            log_path
        };
        let log = std::fs::read_to_string(&log_file).unwrap();
        assert_eq!(
            code,
            Some(1),
            "distributed {distributed}: exits with an error, not a hang: {log}"
        );
        assert!(log.contains("No space left on device"), "names the cause: {log}");
        let checkpointed = state(&dir, "checkpoint")["updates"].as_u64().unwrap();
        assert!(checkpointed >= 2, "the checkpoint before the disk filled is intact");
        if distributed {
            let url = std::fs::read_to_string(dir.join("listen.addr")).unwrap();
            let actors = std::fs::read_dir("/proc")
                .unwrap()
                .filter_map(|e| e.ok())
                .filter(|e| {
                    std::fs::read_to_string(e.path().join("cmdline"))
                        .is_ok_and(|c| c.starts_with(bin("actor").to_str().unwrap()) && c.contains(url.as_str()))
                })
                .filter(|e| std::fs::read_to_string(e.path().join("stat")).is_ok_and(|s| !s.contains(") Z ")))
                .count();
            assert_eq!(actors, 0, "the local actors were stopped");
        }
        disk.free();
        let mut resume = vec!["--resume", dir.to_str().unwrap(), "--total-steps", "4096"];
        if distributed {
            resume.extend(["--listen", "127.0.0.1:0", "--local-actors", "2"]);
        }
        let out = learner(&args(&dir, &resume));
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let steps: Vec<u64> = soap_tests::progress_columns(&dir)["env_steps"]
            .iter()
            .map(|&x| x as u64)
            .collect();
        assert!(
            steps.windows(2).all(|w| w[0] < w[1]),
            "each row once, in order: {steps:?}"
        );
        assert_eq!(*steps.last().unwrap(), 4096);
    }
}

/// A crash that left the current checkpoint unreadable (here: a truncated state.json) falls
/// back to `checkpoint.old`, and the run resumes from it.
#[test]
fn unreadable_checkpoint_falls_back_to_the_previous_one() {
    let dir = scratch_dir("loop-fallback");
    let mut a = CORRIDOR.to_vec();
    a.extend_from_slice(&["--total-steps", "1024", "--stop-at", "512", "--checkpoint-every", "2"]);
    assert!(learner(&args(&dir, &a)).status.success());
    let old_updates = state(&dir, "checkpoint.old")["updates"].as_u64().unwrap();
    std::fs::write(dir.join("checkpoint/state.json"), b"{\"config\": {").unwrap();
    let out = learner(&args(&dir, &["--resume", dir.to_str().unwrap()]));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("previous checkpoint"), "says it fell back: {stderr}");
    assert!(old_updates >= 2);
    assert_eq!(summary(&dir)["env_steps"].as_u64().unwrap(), 1024);
}

/// A crash between the two renames of a save leaves `checkpoint.old` (the previous one), no
/// `checkpoint`, and the new one complete in `checkpoint.tmp`: the resume takes the new one, so
/// nothing trained is lost. With `checkpoint.tmp` incomplete it falls back to `checkpoint.old`.
#[test]
fn a_crash_between_the_checkpoint_renames_resumes_from_the_newest_complete_one() {
    for complete in [true, false] {
        let dir = scratch_dir(&format!("loop-renames-{complete}"));
        let mut a = CORRIDOR.to_vec();
        a.extend_from_slice(&["--total-steps", "1024", "--stop-at", "448", "--checkpoint-every", "2"]);
        assert!(learner(&args(&dir, &a)).status.success());
        let (new_updates, old_updates) = (
            state(&dir, "checkpoint")["updates"].as_u64().unwrap(),
            state(&dir, "checkpoint.old")["updates"].as_u64().unwrap(),
        );
        assert!(new_updates > old_updates);
        // The state between `checkpoint -> checkpoint.old` and `checkpoint.tmp -> checkpoint`.
        std::fs::rename(dir.join("checkpoint"), dir.join("checkpoint.tmp")).unwrap();
        if !complete {
            std::fs::write(dir.join("checkpoint.tmp/model.safetensors"), b"torn").unwrap();
        }
        let out = learner(&args(&dir, &["--resume", dir.to_str().unwrap(), "--stop-at", "0"]));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{stderr}");
        let resumed = state(&dir, "checkpoint")["updates"].as_u64().unwrap();
        let want = if complete { new_updates } else { old_updates };
        assert_eq!(
            resumed, want,
            "complete tmp {complete}: resumed from the newest complete checkpoint; {stderr}"
        );
        assert!(
            complete || stderr.contains("checkpoint.old"),
            "says it fell back: {stderr}"
        );
    }
}

/// A state.json whose config no longer validates (batch_size 0 used to panic under a lock) is
/// refused with one line when there is nothing to fall back to.
#[test]
fn resume_with_an_invalid_config_is_refused() {
    let dir = scratch_dir("loop-badconfig");
    let mut a = CORRIDOR.to_vec();
    a.extend_from_slice(&["--total-steps", "1024", "--stop-at", "256", "--checkpoint-every", "0"]);
    assert!(learner(&args(&dir, &a)).status.success());
    assert!(!dir.join("checkpoint.old").exists(), "one checkpoint only");
    let mut s = state(&dir, "checkpoint");
    s["config"]["ppo"]["batch_size"] = 0.into();
    std::fs::write(dir.join("checkpoint/state.json"), serde_json::to_vec(&s).unwrap()).unwrap();
    one_line_error(&learner(&["--resume", dir.to_str().unwrap()]), 2, "batch_size");
}
