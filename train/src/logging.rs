//! The learner's log setup (also `cluster_bench`'s): `tracing` events to stderr, filtered by `RUST_LOG`
//! (default `info`), so operators choose verbosity per module (`RUST_LOG=soap_train=debug`).
//!
//! A terminal progress bar on the same stderr would be torn by log lines written under it, so
//! the bar can install a [`StderrGuard`] that each log line's write runs inside (it clears the
//! bar, lets the line through, and redraws).
use std::io::IsTerminal;
use std::io::Write;
use std::sync::RwLock;
use tracing_subscriber::EnvFilter;

/// Runs a log line's write to stderr (the closure) at a moment the guard chooses.
pub type StderrGuard = Box<dyn Fn(&mut dyn FnMut()) + Send + Sync>;

static STDERR_GUARD: RwLock<Option<StderrGuard>> = RwLock::new(None);

/// Installs (`Some`) or removes (`None`) the guard log lines are written through.
pub fn set_stderr_guard(guard: Option<StderrGuard>) {
    *STDERR_GUARD.write().unwrap_or_else(|e| e.into_inner()) = guard;
}

/// Stderr, through the guard when one is installed. tracing writes each event with one
/// `write_all`, so a line is never split by a redraw.
struct GuardedStderr;

impl Write for GuardedStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.write_all(buf).map(|()| buf.len())
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        let mut result = Ok(());
        let mut write = || result = std::io::stderr().write_all(buf);
        match &*STDERR_GUARD.read().unwrap_or_else(|e| e.into_inner()) {
            Some(guard) => guard(&mut write),
            None => write(),
        }
        result
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

/// Installs the stderr subscriber once; later calls (tests, a second binary entry) are no-ops.
/// Colours only on a terminal: redirected logs (a sweep's `learner.log`, CI, containers) stay
/// plain text.
pub fn init() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(|| GuardedStderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .try_init();
}
