//! Training progress: one CSV row per update (`DIR/progress.csv`) and a console line with an ETA.
//!
//! Column names follow the issue contract; the metrics themselves are CleanRL's
//! (`losses/approx_kl`, `losses/clipfrac`, `losses/explained_variance`, `charts/SPS`).
use crate::update::UpdateStats;
use anyhow::{Context, Result};
use soap_common::acting::EpisodeStats;
use std::fs::{File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::Path;
use std::time::{Duration, Instant};

/// The CSV header, in column order.
pub const HEADER: &str = "env_steps,updates,episodes,ep_return_mean,ep_len_mean,sps,policy_loss,\
value_loss,entropy,approx_kl,clipfrac,explained_variance";

/// One update's figures.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ProgressRow {
    /// Environment steps so far (all envs).
    pub env_steps: u64,
    /// Updates so far.
    pub updates: u64,
    /// Finished episodes so far.
    pub episodes: u64,
    /// Mean return of the last 100 finished episodes (SB3 `ep_rew_mean`); NaN before the first.
    pub ep_return_mean: f64,
    /// Mean length of the last 100 finished episodes.
    pub ep_len_mean: f64,
    /// Environment steps per wall-clock second since the run (or resume) started.
    pub sps: f64,
    /// Mean policy loss over the update's minibatches.
    pub policy_loss: f64,
    /// Mean value loss.
    pub value_loss: f64,
    /// Mean per-option policy entropy.
    pub entropy: f64,
    /// Mean approx_kl (CleanRL's `(r − 1) − log r` estimator).
    pub approx_kl: f64,
    /// Fraction of samples whose ratio left [1−ε, 1+ε].
    pub clipfrac: f64,
    /// 1 − Var(R − V)/Var(R) on the rollout, with ζ-weighted option values.
    pub explained_variance: f64,
}

impl ProgressRow {
    /// The row after an update: counters, the episode window and the update's losses.
    pub fn new(env_steps: u64, updates: u64, episodes: &EpisodeStats, sps: f64, stats: &UpdateStats) -> Self {
        Self {
            env_steps,
            updates,
            episodes: episodes.total(),
            ep_return_mean: episodes.mean_return(),
            ep_len_mean: episodes.mean_len(),
            sps,
            policy_loss: stats.policy_loss,
            value_loss: stats.value_loss,
            entropy: stats.entropy,
            approx_kl: stats.approx_kl,
            clipfrac: stats.clipfrac,
            explained_variance: stats.explained_variance,
        }
    }
}

impl ProgressRow {
    fn csv(&self) -> String {
        format!(
            "{},{},{},{},{},{:.1},{},{},{},{},{},{}",
            self.env_steps,
            self.updates,
            self.episodes,
            self.ep_return_mean,
            self.ep_len_mean,
            self.sps,
            self.policy_loss,
            self.value_loss,
            self.entropy,
            self.approx_kl,
            self.clipfrac,
            self.explained_variance
        )
    }
}

/// Writes progress rows and prints a console line at most every `interval`.
pub struct ProgressLog {
    csv: BufWriter<File>,
    label: String,
    total_steps: u64,
    started: Instant,
    started_steps: u64,
    last_print: Option<Instant>,
    interval: Duration,
    quiet: bool,
}

impl ProgressLog {
    /// Opens `dir/progress.csv`, appending when it exists (a resumed run continues its file).
    pub fn open(dir: &Path, label: String, total_steps: u64, start_steps: u64, quiet: bool) -> Result<Self> {
        let path = dir.join("progress.csv");
        let fresh = !path.exists();
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        let mut csv = BufWriter::new(file);
        if fresh {
            writeln!(csv, "{HEADER}")?;
        }
        Ok(Self {
            csv,
            label,
            total_steps,
            started: Instant::now(),
            started_steps: start_steps,
            last_print: None,
            interval: Duration::from_secs(2),
            quiet,
        })
    }

    /// Environment steps per second since this log was opened.
    pub fn sps(&self, env_steps: u64) -> f64 {
        let secs = self.started.elapsed().as_secs_f64().max(1e-9);
        (env_steps.saturating_sub(self.started_steps)) as f64 / secs
    }

    /// Appends a row; prints a console line when the interval has passed or training is done.
    pub fn record(&mut self, row: &ProgressRow) -> Result<()> {
        writeln!(self.csv, "{}", row.csv()).context("cannot write progress.csv")?;
        let done = row.env_steps >= self.total_steps;
        let due = self.last_print.is_none_or(|t| t.elapsed() >= self.interval);
        if !self.quiet && (due || done) {
            self.last_print = Some(Instant::now());
            let left = self.total_steps.saturating_sub(row.env_steps) as f64;
            let eta = if row.sps > 0.0 { left / row.sps } else { f64::NAN };
            eprintln!(
                "[{}] {}/{} steps ({:.0}%) | updates {} | episodes {} | return {:.3} | {:.0} sps | eta {}",
                self.label,
                row.env_steps,
                self.total_steps,
                100.0 * row.env_steps as f64 / self.total_steps as f64,
                row.updates,
                row.episodes,
                row.ep_return_mean,
                row.sps,
                format_secs(eta)
            );
        }
        Ok(())
    }

    /// Flushes the CSV (also done on drop, but errors are only visible here).
    pub fn flush(&mut self) -> Result<()> {
        self.csv.flush().context("cannot flush progress.csv")
    }
}

fn format_secs(s: f64) -> String {
    if !s.is_finite() {
        return "?".into();
    }
    let s = s.round() as u64;
    match s {
        0..=59 => format!("{s}s"),
        60..=3599 => format!("{}m{:02}s", s / 60, s % 60),
        _ => format!("{}h{:02}m", s / 3600, (s % 3600) / 60),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_has_every_header_column() {
        let cols = ProgressRow::default().csv().split(',').count();
        assert_eq!(cols, HEADER.split(',').count());
        assert_eq!(format_secs(75.0), "1m15s");
    }
}
