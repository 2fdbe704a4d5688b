//! Runs a [`Plan`]'s runs as child `learner` processes, `jobs` at a time.
//!
//! Each child is this very binary (`std::env::current_exe`), started fresh or with
//! `--resume DIR` as [`RunState`] says, its stdout and stderr appended to `DIR/learner.log`.
//! A child that fails is reported (name, exit code, log) and the others go on. SIGINT/SIGTERM
//! to the sweep ([`soap_train::shutdown`]) starts no new child and passes SIGTERM to the running
//! ones, which checkpoint and exit (ARCHITECTURE.md, "Checkpoints"); a re-run of the sweep continues
//! them. Children also get SIGTERM if the sweep itself dies (`PR_SET_PDEATHSIG`), so none is
//! left training unwatched.
use super::grid::{Plan, PlannedRun};
use super::progress::{Snapshot, SweepProgress};
use super::state::{finished_summary, RunState};
use anyhow::{Context, Result};
use soap_train::shutdown;
use std::fs::OpenOptions;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};
use tokio_util::sync::CancellationToken;

/// Exit code of a child that found the sweep gone before it could start (128 + SIGTERM, as if
/// the death signal had reached it).
const ORPHANED_EXIT: libc::c_int = 128 + libc::SIGTERM;

/// How long children get to checkpoint after SIGTERM before they are killed.
const STOP_GRACE: Duration = Duration::from_secs(120);
/// How often children are polled.
const POLL: Duration = Duration::from_millis(100);
/// How often the running children's progress.csv files are read for the progress line.
const STEPS_EVERY: Duration = Duration::from_secs(2);

/// A run that did not finish.
#[derive(Clone, Debug, PartialEq)]
pub struct Failure {
    /// The run's name.
    pub name: String,
    /// What happened: the exit code or signal, or why it was not started.
    pub reason: String,
    /// The child's log.
    pub log: PathBuf,
}

/// How the sweep's runs ended.
#[derive(Clone, Debug, Default)]
pub struct Outcome {
    /// Runs that failed or could not start.
    pub failed: Vec<Failure>,
    /// Runs skipped because they had finished before.
    pub skipped: usize,
    /// A signal stopped the sweep before every run finished.
    pub interrupted: bool,
}

/// A child training one run of the plan.
struct Running {
    index: usize,
    child: Child,
}

/// Runs every unfinished run of `plan` with at most `jobs` children at once.
pub fn run_all(plan: &Plan, jobs: usize, quiet: bool) -> Result<Outcome> {
    let exe = std::env::current_exe().context("cannot find the learner binary to run the sweep's runs")?;
    let mut sweep = Sweep::new(plan, jobs, exe);
    let stop = CancellationToken::new();
    let watcher = watch_signals(&stop)?;
    let total_steps: u64 = plan.runs.iter().map(|r| r.config.total_steps).sum();
    let mut progress = SweepProgress::new(plan.runs.len(), total_steps, quiet);
    loop {
        if stop.is_cancelled() && sweep.stopping_since.is_none() {
            sweep.begin_stopping();
        }
        sweep.kill_after_grace();
        let event = sweep.reap();
        // Started after reaping, so a finished run's slot is filled before progress is shown.
        if sweep.stopping_since.is_none() {
            sweep.fill_slots();
        }
        let now = sweep.snapshot(event);
        let over = sweep.is_over();
        progress.show(now, event || over);
        if over {
            break;
        }
        std::thread::sleep(POLL);
    }
    drop(progress);
    stop.cancel();
    let _ = watcher.join();
    Ok(sweep.outcome)
}

/// SIGINT/SIGTERM cancel `stop`, watched on a thread of its own (the sweep's loop sleeps).
fn watch_signals(stop: &CancellationToken) -> Result<std::thread::JoinHandle<()>> {
    let signals = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("cannot start the signal watcher")?;
    std::thread::Builder::new()
        .name("sweep-signals".into())
        .spawn({
            let stop = stop.clone();
            move || signals.block_on(shutdown::watch_signals(stop, None))
        })
        .context("cannot start the signal watcher")
}

/// A sweep under way: the runs waiting, the children running, and what became of the others.
struct Sweep<'a> {
    plan: &'a Plan,
    jobs: usize,
    exe: PathBuf,
    threads: usize,
    outcome: Outcome,
    /// Runs to start, popped from the back (so in plan order), with how to start each.
    queue: Vec<(usize, RunState)>,
    finished: Vec<bool>,
    running: Vec<Running>,
    /// The env steps of each running run's progress.csv when last read.
    live_steps: Vec<u64>,
    last_steps_read: Option<Instant>,
    /// When a signal asked the sweep to stop.
    stopping_since: Option<Instant>,
}

impl<'a> Sweep<'a> {
    /// Sorts `plan`'s runs into finished before (skipped), in conflict (failed) and to run.
    fn new(plan: &'a Plan, jobs: usize, exe: PathBuf) -> Self {
        let mut outcome = Outcome::default();
        let mut queue = Vec::new();
        let mut finished = vec![false; plan.runs.len()];
        for (index, run) in plan.runs.iter().enumerate() {
            match RunState::of(run) {
                RunState::Done(_) => {
                    finished[index] = true;
                    outcome.skipped += 1;
                }
                RunState::Conflict(reason) => outcome.failed.push(Failure {
                    name: run.name.clone(),
                    reason,
                    log: log_path(run),
                }),
                state => queue.push((index, state)),
            }
        }
        if outcome.skipped > 0 {
            tracing::info!(
                "[sweep] {} of {} runs finished before: skipped",
                outcome.skipped,
                plan.runs.len()
            );
        }
        queue.reverse(); // popped from the back: runs start in plan order
        Self {
            plan,
            jobs,
            exe,
            threads: child_threads(jobs),
            outcome,
            queue,
            finished,
            running: Vec::new(),
            live_steps: vec![0; plan.runs.len()],
            last_steps_read: None,
            stopping_since: None,
        }
    }

    /// A signal came: no new child starts, the running ones get SIGTERM to checkpoint and exit.
    fn begin_stopping(&mut self) {
        self.stopping_since = Some(Instant::now());
        self.outcome.interrupted = !(self.queue.is_empty() && self.running.is_empty());
        if !self.running.is_empty() {
            tracing::info!(
                "[sweep] stopping: {} running runs checkpoint and exit",
                self.running.len()
            );
        }
        for r in &self.running {
            signal(&r.child, libc::SIGTERM);
        }
    }

    /// Children still running [`STOP_GRACE`] after the stop get SIGKILL.
    fn kill_after_grace(&self) {
        if let Some(since) = self.stopping_since {
            if since.elapsed() > STOP_GRACE {
                for r in &self.running {
                    signal(&r.child, libc::SIGKILL);
                }
            }
        }
    }

    /// Collects the children that exited and judges each; whether any did.
    fn reap(&mut self) -> bool {
        let mut event = false;
        let mut still = Vec::with_capacity(self.running.len());
        for mut r in std::mem::take(&mut self.running) {
            match r.child.try_wait() {
                Ok(None) => still.push(r),
                Ok(Some(status)) => {
                    event = true;
                    self.exited(r.index, status);
                }
                Err(e) => {
                    event = true;
                    let run = &self.plan.runs[r.index];
                    self.outcome.failed.push(Failure {
                        name: run.name.clone(),
                        reason: format!("cannot wait for the child: {e}"),
                        log: log_path(run),
                    });
                }
            }
        }
        self.running = still;
        event
    }

    /// Notes how the child of run `index` ended.
    fn exited(&mut self, index: usize, status: ExitStatus) {
        let run = &self.plan.runs[index];
        match judge(run, status, self.stopping_since.is_some()) {
            Judged::Finished => {
                self.finished[index] = true;
                tracing::info!("[sweep] done {}", run.name);
            }
            Judged::Stopped => tracing::info!("[sweep] stopped {} (resumable)", run.name),
            Judged::Failed(reason) => {
                tracing::warn!("[sweep] FAILED {}: {reason}; log {}", run.name, log_path(run).display());
                self.outcome.failed.push(Failure {
                    name: run.name.clone(),
                    reason,
                    log: log_path(run),
                });
            }
        }
    }

    /// Starts queued runs until `jobs` children run or the queue is empty.
    fn fill_slots(&mut self) {
        while self.running.len() < self.jobs {
            let Some((index, state)) = self.queue.pop() else { break };
            let run = &self.plan.runs[index];
            match spawn(&self.exe, run, &state, self.threads) {
                Ok(child) => {
                    tracing::info!(
                        "[sweep] start {} ({})",
                        run.name,
                        if state == RunState::Resume { "resumed" } else { "fresh" }
                    );
                    self.running.push(Running { index, child });
                }
                Err(e) => self.outcome.failed.push(Failure {
                    name: run.name.clone(),
                    reason: format!("cannot start: {e:#}"),
                    log: log_path(run),
                }),
            }
        }
    }

    /// The figures of the progress line; the running runs' progress.csv files are read again
    /// after an `event` or every [`STEPS_EVERY`].
    fn snapshot(&mut self, event: bool) -> Snapshot {
        if self.last_steps_read.is_none_or(|t| t.elapsed() >= STEPS_EVERY) || event {
            self.last_steps_read = Some(Instant::now());
            for r in &self.running {
                self.live_steps[r.index] = steps_so_far(&self.plan.runs[r.index]);
            }
        }
        let steps = self
            .plan
            .runs
            .iter()
            .enumerate()
            .map(|(i, run)| {
                if self.finished[i] {
                    run.config.total_steps
                } else {
                    self.live_steps[i]
                }
            })
            .sum();
        Snapshot {
            done: self.finished.iter().filter(|&&f| f).count(),
            failed: self.outcome.failed.len(),
            running: self.running.len(),
            steps,
        }
    }

    /// Nothing runs and nothing more will start.
    fn is_over(&self) -> bool {
        self.running.is_empty() && (self.queue.is_empty() || self.stopping_since.is_some())
    }
}

enum Judged {
    Finished,
    Stopped,
    Failed(String),
}

/// A child's exit, in the sweep's terms.
fn judge(run: &PlannedRun, status: ExitStatus, stopping: bool) -> Judged {
    use std::os::unix::process::ExitStatusExt;
    let done = finished_summary(run).is_some();
    if status.success() && done {
        return Judged::Finished;
    }
    if stopping {
        return Judged::Stopped;
    }
    match (status.code(), status.signal()) {
        (Some(0), _) => Judged::Failed("exited 0 short of its budget".into()),
        (Some(code), _) => Judged::Failed(format!("exit code {code}")),
        (None, Some(sig)) => Judged::Failed(format!("killed by signal {sig}")),
        (None, None) => Judged::Failed("ended without an exit code".into()),
    }
}

/// Learner threads per child: the cores shared out among the `jobs` children (at least one),
/// so that a full sweep does not oversubscribe the machine (each learner's default `--threads`
/// is every core). Results depend on a run's thread count only in the last bits of its
/// gradient sums (ARCHITECTURE.md, "The fast learner"); summary.json records the count.
fn child_threads(jobs: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    (cores / jobs.max(1)).max(1)
}

/// Starts `run`'s child as `state` says, output appended to its log.
fn spawn(exe: &Path, run: &PlannedRun, state: &RunState, threads: usize) -> Result<Child> {
    std::fs::create_dir_all(&run.dir).with_context(|| format!("cannot create {}", run.dir.display()))?;
    let log = OpenOptions::new()
        .create(true)
        .append(true)
        .open(log_path(run))
        .with_context(|| format!("cannot open {}", log_path(run).display()))?;
    let mut cmd = Command::new(exe);
    match state {
        RunState::Resume => cmd.arg("--resume").arg(&run.dir),
        _ => cmd.args(&run.args).arg("--run-dir").arg(&run.dir),
    };
    cmd.arg("--threads").arg(threads.to_string());
    cmd.stdin(Stdio::null()).stdout(log.try_clone()?).stderr(log);
    // SAFETY: getpid is async-signal-safe.
    die_with(&mut cmd, unsafe { libc::getpid() });
    cmd.spawn().with_context(|| format!("cannot run {}", exe.display()))
}

/// Makes `cmd`'s child get SIGTERM when `parent` (this process, its pid read before the fork)
/// dies. A child whose parent is already someone else when it sets PDEATHSIG (the sweep died
/// between fork and prctl) would never get the signal, so it exits at once instead of training
/// unwatched.
fn die_with(cmd: &mut Command, parent: libc::pid_t) {
    // SAFETY: prctl, getppid and _exit are async-signal-safe and touch no memory of the
    // parent; they run in the child between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            if libc::getppid() != parent {
                libc::_exit(ORPHANED_EXIT);
            }
            Ok(())
        });
    }
}

fn signal(child: &Child, sig: libc::c_int) {
    if let Ok(pid) = libc::pid_t::try_from(child.id()) {
        // SAFETY: plain syscall on a child we have not reaped yet (so the pid is still ours).
        unsafe {
            libc::kill(pid, sig);
        }
    }
}

/// `DIR/learner.log`.
pub fn log_path(run: &PlannedRun) -> PathBuf {
    run.dir.join("learner.log")
}

/// The env steps of the last row in the run's progress.csv (0 before the first).
fn steps_so_far(run: &PlannedRun) -> u64 {
    soap_train::progress::read(&run.dir.join("progress.csv"))
        .ok()
        .and_then(|rows| rows.last().map(|r| r.env_steps))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A child started for a parent that is not its parent any more exits with
    /// [`ORPHANED_EXIT`] before exec; for its real parent it runs.
    #[test]
    fn a_child_whose_parent_is_gone_does_not_run() {
        let mut orphan = Command::new("true");
        // pid 1 stands for "someone else": the child's parent is this test process.
        die_with(&mut orphan, 1);
        assert_eq!(orphan.status().unwrap().code(), Some(ORPHANED_EXIT));
        let mut child = Command::new("true");
        // SAFETY: getpid is async-signal-safe.
        die_with(&mut child, unsafe { libc::getpid() });
        assert!(child.status().unwrap().success());
    }
}
