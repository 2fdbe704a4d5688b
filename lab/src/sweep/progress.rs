//! The sweep's one progress line for the whole grid, in env steps of all its runs: an
//! `indicatif` bar when stderr is a terminal, else a plain log line every
//! [`PLAIN_INTERVAL`] (CI logs, containers), as the learner's own progress does
//! ([`soap_train::progress`]). Events (a run started, finished, failed) are log lines, written
//! through the bar so it is not torn.
use indicatif::{HumanDuration, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::time::{Duration, Instant};

/// How often the plain line is printed when nothing else happens.
pub const PLAIN_INTERVAL: Duration = Duration::from_secs(10);

/// Where the grid stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Snapshot {
    /// Runs finished (including those skipped as already done).
    pub done: usize,
    /// Runs failed.
    pub failed: usize,
    /// Child processes running now.
    pub running: usize,
    /// Env steps done over all runs (finished runs count their budget).
    pub steps: u64,
}

/// The console side of a sweep.
pub struct SweepProgress {
    bar: Option<ProgressBar>,
    runs: usize,
    total_steps: u64,
    started: Instant,
    /// Steps already done when this sweep invocation started (skipped or resumed runs): the
    /// ETA counts only what this invocation trains.
    start_steps: Option<u64>,
    last_line: Option<Instant>,
}

impl SweepProgress {
    /// Progress over `runs` runs of `total_steps` env steps together.
    pub fn new(runs: usize, total_steps: u64, quiet: bool) -> Self {
        let bar = (!quiet && std::io::stderr().is_terminal()).then(|| {
            let bar = ProgressBar::with_draw_target(Some(total_steps), ProgressDrawTarget::stderr_with_hz(2));
            let style =
                ProgressStyle::with_template("[sweep] [{elapsed_precise}] {wide_bar} {percent}% | {msg} | eta {eta}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar())
                    .progress_chars("=> ");
            bar.set_style(style);
            let shown = bar.clone();
            soap_train::logging::set_stderr_guard(Some(Box::new(move |write| shown.suspend(write))));
            bar
        });
        Self {
            bar,
            runs,
            total_steps,
            started: Instant::now(),
            start_steps: None,
            last_line: None,
        }
    }

    /// Shows `now`: moves the bar, or prints the plain line when it is due (or `force`).
    pub fn show(&mut self, now: Snapshot, force: bool) {
        let start = *self.start_steps.get_or_insert(now.steps);
        let runs = format!(
            "{}/{} runs done, {} running, {} failed",
            now.done, self.runs, now.running, now.failed
        );
        if let Some(bar) = &self.bar {
            bar.set_position(now.steps.min(self.total_steps));
            bar.set_message(runs);
            return;
        }
        if !(force || self.last_line.is_none_or(|t| t.elapsed() >= PLAIN_INTERVAL)) {
            return;
        }
        self.last_line = Some(Instant::now());
        let elapsed = self.started.elapsed();
        let rate = now.steps.saturating_sub(start) as f64 / elapsed.as_secs_f64().max(1e-9);
        let left = self.total_steps.saturating_sub(now.steps) as f64;
        let eta = if left == 0.0 {
            "none left".into()
        } else if rate > 0.0 {
            HumanDuration(Duration::from_secs_f64(left / rate)).to_string()
        } else {
            "?".into()
        };
        tracing::info!(
            "[sweep] {runs} | {}/{} env steps ({:.0}%) | elapsed {} | eta {eta}",
            now.steps,
            self.total_steps,
            100.0 * now.steps as f64 / self.total_steps.max(1) as f64,
            HumanDuration(elapsed),
        );
    }
}

impl Drop for SweepProgress {
    /// Leaves the bar's last state on screen; later log lines go below it.
    fn drop(&mut self) {
        if let Some(bar) = self.bar.take() {
            soap_train::logging::set_stderr_guard(None);
            bar.abandon();
        }
    }
}
