//! Shutdown on SIGINT/SIGTERM: a signal cancels the run's [`CancellationToken`]; the training
//! loop and every source wait on it, stop at the next rollout boundary, write a final
//! checkpoint and let their actors go.
//!
//! A Python env stepped in this process cannot be interrupted: when the loop has not reached
//! its exit path [`GRACE`] after the signal (a `step()` that hangs or crawls), the watcher
//! writes the checkpoint of the last rollout boundary ([`LastBoundary`]) and ends the process
//! with [`TERMINATED_EXIT`], instead of waiting for the call.
use crate::checkpoint::Snapshot;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio_util::sync::CancellationToken;

/// How long after a signal the loop may take to reach its exit path before [`LastBoundary`]
/// takes over.
pub const GRACE: Duration = Duration::from_secs(5);

/// Exit code of a run stopped by [`LastBoundary`]: 128 + SIGTERM, as a process a signal ended
/// (the run never reached its exit path, so it has no summary.json).
pub const TERMINATED_EXIT: i32 = 143;

/// The checkpoint of the last rollout boundary, kept in memory by a loop that steps Python envs
/// in this process, for a stop that cannot wait for it: after a signal ([`watch_signals`]) or
/// when an env call overruns `gym.step_timeout`.
#[derive(Clone)]
pub struct LastBoundary {
    run_dir: PathBuf,
    /// None once the loop has reached its exit path (it writes its own final checkpoint).
    snapshot: Arc<Mutex<Option<Snapshot>>>,
}

impl LastBoundary {
    /// Nothing kept yet; `run_dir` is where it will be written.
    pub fn new(run_dir: PathBuf) -> Self {
        LastBoundary {
            run_dir,
            snapshot: Arc::new(Mutex::new(None)),
        }
    }

    /// Keeps `snapshot` as the state to stop at.
    pub fn keep(&self, snapshot: Snapshot) {
        *self.snapshot.lock().unwrap_or_else(|e| e.into_inner()) = Some(snapshot);
    }

    /// The loop has reached its exit path: nothing is written for it any more.
    pub fn release(&self) {
        self.snapshot.lock().unwrap_or_else(|e| e.into_inner()).take();
    }

    /// Writes the kept checkpoint and exits with `code`, saying why; returns when nothing is
    /// kept (the loop is on its exit path).
    pub fn stop(&self, why: &str, code: i32) {
        let guard = self.snapshot.lock().unwrap_or_else(|e| e.into_inner());
        let Some(snapshot) = guard.as_ref() else { return };
        tracing::error!(
            "{why}: writing the checkpoint of update {} (the last rollout boundary) and exiting",
            snapshot.state().updates
        );
        snapshot.write_and_exit(&self.run_dir, code)
    }
}

/// Cancels `token` at the first SIGINT or SIGTERM (or returns when `token` is cancelled for
/// another reason, so the task never outlives the run). With `boundary`, a loop still running
/// [`GRACE`] later is stopped at its last rollout boundary.
pub async fn watch_signals(token: CancellationToken, boundary: Option<LastBoundary>) {
    use tokio::signal::unix::{signal, SignalKind};
    let (Ok(mut term), Ok(mut int)) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) else {
        tracing::warn!("cannot install signal handlers: SIGINT/SIGTERM will not checkpoint");
        return;
    };
    let name = tokio::select! {
        _ = term.recv() => "SIGTERM",
        _ = int.recv() => "SIGINT",
        _ = token.cancelled() => return,
    };
    tracing::info!("{name} received, stopping with a final checkpoint");
    token.cancel();
    let Some(boundary) = boundary else { return };
    tokio::time::sleep(GRACE).await;
    let busy = soap_envs::gym::watchdog::in_flight()
        .map(|what| format!(": {what} has not returned"))
        .unwrap_or_default();
    boundary.stop(
        &format!("the run did not stop within {GRACE:?} of {name}{busy}"),
        TERMINATED_EXIT,
    );
}
