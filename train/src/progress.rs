//! Training progress: one CSV row per update (`DIR/progress.csv`), the same figures as
//! TensorBoard scalars under SB3's tag names (`DIR/events.out.tfevents.*`), and on the console a
//! progress bar when stderr is a terminal, else a periodic line with an ETA.
//!
//! Column names are the ones README.md lists for progress.csv; the metrics themselves are CleanRL's
//! (`losses/approx_kl`, `losses/clipfrac`, `losses/explained_variance`, `charts/SPS`).
use crate::tensorboard::EventWriter;
use crate::update::UpdateStats;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::{Deserialize, Serialize};
use soap_common::acting::EpisodeStats;
use soap_common::loss::LossStats;
use std::fs::File;
use std::io::IsTerminal;
use std::path::Path;
use std::time::{Duration, Instant};

/// One update's figures.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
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
    /// The loss scalars' means over the update's minibatches (five columns, in field order).
    pub losses: LossStats,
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
            losses: stats.losses,
            explained_variance: stats.explained_variance,
        }
    }
}

/// The column names, in order (the field names of [`ProgressRow`], those of its
/// [`LossStats`] in their place).
pub const HEADER: [&str; 12] = [
    "env_steps",
    "updates",
    "episodes",
    "ep_return_mean",
    "ep_len_mean",
    "sps",
    "policy_loss",
    "value_loss",
    "entropy",
    "approx_kl",
    "clipfrac",
    "explained_variance",
];

/// Reads every row of a `progress.csv`. A last line without its newline is a row a crash or a
/// full disk cut short: it is dropped (rows are written whole, newline last); anything else
/// malformed is an error, a header other than [`HEADER`] too. Rows are read by position (the
/// header fixes the positions): the columns of the embedded [`LossStats`] have no name of
/// their own in serde's view of [`ProgressRow`].
pub fn read(path: &Path) -> Result<Vec<ProgressRow>> {
    read_rows(path, &HEADER)
}

/// Reads every row of a CSV file the learner appends to row by row (`progress.csv`, `eval.csv`)
/// as [`read`] says, with `header` its column names in order.
pub fn read_rows<T: serde::de::DeserializeOwned>(path: &Path, header: &[&str]) -> Result<Vec<T>> {
    let bytes = std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    let mut reader = csv::Reader::from_reader(&bytes[..whole]);
    let malformed = || format!("malformed {}", path.display());
    let found = reader.headers().with_context(malformed)?;
    // An empty file has no header (and no rows).
    if !found.is_empty() && found.iter().ne(header.iter().copied()) {
        anyhow::bail!("{}: header {:?} is not {:?}", malformed(), found, header);
    }
    reader
        .records()
        .map(|record| record?.deserialize(None))
        .collect::<Result<Vec<T>, _>>()
        .with_context(malformed)
}

impl ProgressRow {
    /// The row as progress.csv holds it, newline last.
    pub fn to_line(&self) -> Result<Vec<u8>> {
        let mut line = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        line.serialize(self).context("cannot format a progress row")?;
        line.into_inner().context("cannot format a progress row")
    }

    /// A row from its progress.csv line.
    pub fn from_line(line: &str) -> Result<Self> {
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .from_reader(line.as_bytes());
        let record = reader.records().next().context("an empty progress row")??;
        record.deserialize(None).context("a malformed progress row")
    }
}

/// serde for an optional row as its progress.csv line: JSON has no NaN (a mean return before the
/// first episode), and the line is the file's own bytes, so a row put back equals the one lost.
pub mod as_line {
    use super::ProgressRow;
    use serde::{de::Error as _, ser::Error as _, Deserialize, Deserializer, Serializer};

    /// Writes `row` as its line (a string), or nothing.
    pub fn serialize<S: Serializer>(row: &Option<ProgressRow>, s: S) -> Result<S::Ok, S::Error> {
        match row {
            None => s.serialize_none(),
            Some(r) => {
                let line = r.to_line().map_err(S::Error::custom)?;
                s.serialize_some(std::str::from_utf8(&line).map_err(S::Error::custom)?.trim_end())
            }
        }
    }

    /// Reads what [`serialize`] wrote.
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<ProgressRow>, D::Error> {
        Option::<String>::deserialize(d)?
            .map(|line| ProgressRow::from_line(&line).map_err(|e| D::Error::custom(format!("{e:#}"))))
            .transpose()
    }
}

impl ProgressRow {
    /// The row as SB3 logs it: its tag names, `train/entropy_loss` as minus the entropy (SB3's
    /// entropy *loss*), and no episode figures before the first episode ends.
    pub fn tensorboard_scalars(&self, learning_rate: f64) -> Vec<(&'static str, f32)> {
        let mut out = Vec::with_capacity(10);
        if !self.ep_return_mean.is_nan() {
            out.push(("rollout/ep_rew_mean", self.ep_return_mean as f32));
        }
        if !self.ep_len_mean.is_nan() {
            out.push(("rollout/ep_len_mean", self.ep_len_mean as f32));
        }
        out.extend([
            ("train/policy_gradient_loss", self.losses.policy_loss as f32),
            ("train/value_loss", self.losses.value_loss as f32),
            ("train/entropy_loss", -self.losses.entropy as f32),
            ("train/approx_kl", self.losses.approx_kl as f32),
            ("train/clip_fraction", self.losses.clipfrac as f32),
            ("train/explained_variance", self.explained_variance as f32),
            ("train/learning_rate", learning_rate as f32),
            ("time/fps", self.sps as f32),
        ]);
        out
    }
}

/// Where a log starts: a fresh run (all zero), or the counters of the checkpoint a run resumes
/// with that checkpoint's own row.
#[derive(Clone, Copy, Debug, Default)]
pub struct Start {
    /// Environment steps at the checkpoint.
    pub env_steps: u64,
    /// Updates at the checkpoint.
    pub updates: u64,
    /// The row of the checkpoint's last update, which the file may lack when writing it failed
    /// (a full disk) and the checkpoint was saved after.
    pub last_row: Option<ProgressRow>,
}

/// Writes progress rows and TensorBoard events, and shows progress on the console: a bar on a
/// terminal, else a line at most every `interval`.
pub struct ProgressLog {
    /// `progress.csv`, opened to append; each row goes in with one write, unbuffered.
    file: File,
    events: EventWriter,
    /// Shown from the first row on (log lines before training, e.g. actors registering, come
    /// first), when stderr is a terminal.
    bar: Option<ProgressBar>,
    /// A bar only where someone watches: redrawn lines would litter a CI log or a container's.
    use_bar: bool,
    label: String,
    total_steps: u64,
    started: Instant,
    started_steps: u64,
    last_print: Option<Instant>,
    interval: Duration,
    quiet: bool,
}

impl ProgressLog {
    /// Opens `dir/progress.csv`. A fresh run (`updates == 0`) starts a new file; a resumed run
    /// continues its file from the checkpoint: rows past `updates` (written after the last
    /// checkpoint by a run that then crashed) and a torn last row are dropped, so the file has
    /// each update once; the checkpoint's own row is put back when the file lacks it. The rows
    /// kept are written aside and renamed over the file ([`crate::run_file`]), never rewritten
    /// in place, so a crash there loses no history.
    pub fn open(dir: &Path, label: String, total_steps: u64, from: Start, quiet: bool) -> Result<Self> {
        let path = dir.join("progress.csv");
        let updates = from.updates;
        let mut kept: Vec<ProgressRow> = if updates > 0 && path.exists() {
            read(&path)?.into_iter().filter(|r| r.updates <= updates).collect()
        } else {
            Vec::new()
        };
        if let Some(row) = from.last_row.filter(|r| r.updates == updates && updates > 0) {
            if kept.last().is_none_or(|k| k.updates < updates) {
                kept.push(row);
            }
        }
        // The header is written here, not by the first row, so a run that ends before its
        // first update still has one.
        let mut start = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        start.write_record(HEADER).context("cannot write progress.csv")?;
        for row in &kept {
            start.serialize(row).context("cannot write progress.csv")?;
        }
        let start = start.into_inner().context("cannot write progress.csv")?;
        crate::run_file::write_atomic(&path, &start)?;
        let file = crate::run_file::append_no_follow(&path)?;
        let events = match updates {
            0 => EventWriter::create(dir),
            _ => EventWriter::resume(dir, from.env_steps),
        }
        .with_context(|| format!("cannot write events in {}", dir.display()))?;
        Ok(Self {
            file,
            events,
            bar: None,
            use_bar: !quiet && std::io::stderr().is_terminal(),
            label,
            total_steps,
            started: Instant::now(),
            started_steps: from.env_steps,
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

    /// Appends a row (and its TensorBoard events at step = env steps, with the update's
    /// learning rate); moves the bar, or prints a console line when the interval has passed or
    /// training is done.
    pub fn record(&mut self, row: &ProgressRow, learning_rate: f64) -> Result<()> {
        self.append(row)?;
        self.events
            .scalars(row.env_steps, &row.tensorboard_scalars(learning_rate))
            .with_context(|| format!("cannot write {}", self.events.path().display()))?;
        let done = row.env_steps >= self.total_steps;
        let left = self.total_steps.saturating_sub(row.env_steps) as f64;
        let eta = if row.sps > 0.0 { left / row.sps } else { f64::NAN };
        if self.use_bar && self.bar.is_none() {
            self.bar = Some(new_bar(&self.label, self.total_steps));
        }
        if let Some(bar) = &self.bar {
            bar.set_position(row.env_steps.min(self.total_steps));
            bar.set_message(format!(
                "{:.0} sps | return {:.3} | eta {}",
                row.sps,
                row.ep_return_mean,
                format_secs(eta)
            ));
            return Ok(());
        }
        let due = self.last_print.is_none_or(|t| t.elapsed() >= self.interval);
        if !self.quiet && (due || done) {
            self.last_print = Some(Instant::now());
            tracing::info!(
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

    /// Writes TensorBoard scalars of something other than an update at `env_steps` (the
    /// evaluations' `eval/*`, [`crate::evaluation`]) into the run's events file.
    pub fn scalars(&mut self, env_steps: u64, values: &[(&str, f32)]) -> Result<()> {
        self.events
            .scalars(env_steps, values)
            .with_context(|| format!("cannot write {}", self.events.path().display()))
    }

    /// Appends `row` whole or not at all: one write per row (a crash loses nothing that was
    /// trained, and `tail -f` works), and a write cut short (a full disk) is truncated away
    /// again, so the file never holds half a row that a later write would run into.
    fn append(&mut self, row: &ProgressRow) -> Result<()> {
        let line = row.to_line()?;
        crate::run_file::append_whole(&mut self.file, &line)
            .with_context(|| format!("cannot write the row of update {} to progress.csv", row.updates))
    }
}

impl Drop for ProgressLog {
    /// Leaves the bar's last state on screen, so log lines after training start below it.
    fn drop(&mut self) {
        if let Some(bar) = self.bar.take() {
            crate::logging::set_stderr_guard(None);
            bar.abandon();
        }
    }
}

/// The terminal bar: env steps of the total, steps/s, mean return and ETA (in the message). Log
/// lines are written through it ([`ProgressBar::suspend`]) while it is shown.
fn new_bar(label: &str, total_steps: u64) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(total_steps), ProgressDrawTarget::stderr_with_hz(4));
    let style = ProgressStyle::with_template("{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} steps | {msg}")
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
    bar.set_style(style);
    bar.set_prefix(format!("[{label}]"));
    let shown = bar.clone();
    crate::logging::set_stderr_guard(Some(Box::new(move |write| shown.suspend(write))));
    bar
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
    fn rows_round_trip_and_a_resume_drops_rows_past_the_checkpoint() {
        let dir = std::env::temp_dir().join(format!("soap-progress-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let row = |u: u64| ProgressRow {
            env_steps: 64 * u,
            updates: u,
            ep_return_mean: f64::NAN,
            ..Default::default()
        };
        let mut log = ProgressLog::open(&dir, "t".into(), 1000, Start::default(), true).unwrap();
        for u in 1..=5 {
            log.record(&row(u), 3e-4).unwrap();
        }
        drop(log);
        let text = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
        assert_eq!(text.lines().next().unwrap(), HEADER.join(","));
        let rows = read(&dir.join("progress.csv")).unwrap();
        assert_eq!(rows.len(), 5);
        assert_eq!(rows[4].env_steps, 320);
        assert!(rows[0].ep_return_mean.is_nan(), "NaN before the first episode survives");
        // Resumed from a checkpoint at update 3: rows 4 and 5 were written after it.
        let at = |u: u64, last_row| Start {
            env_steps: 64 * u,
            updates: u,
            last_row,
        };
        let mut log = ProgressLog::open(&dir, "t".into(), 1000, at(3, Some(row(3))), true).unwrap();
        log.record(&row(4), 3e-4).unwrap();
        drop(log);
        let rows = read(&dir.join("progress.csv")).unwrap();
        assert_eq!(rows.iter().map(|r| r.updates).collect::<Vec<_>>(), vec![1, 2, 3, 4]);
        // A checkpoint at update 5 whose row never reached the file (the disk was full when it
        // was written): the checkpoint's own row is put back, once.
        let mut fifth = row(5);
        fifth.sps = 123.25;
        for _ in 0..2 {
            drop(ProgressLog::open(&dir, "t".into(), 1000, at(5, Some(fifth)), true).unwrap());
        }
        let rows = read(&dir.join("progress.csv")).unwrap();
        assert_eq!(rows.iter().map(|r| r.updates).collect::<Vec<_>>(), vec![1, 2, 3, 4, 5]);
        assert_eq!(rows[4].sps, 123.25);
        assert_eq!(format_secs(75.0), "1m15s");
        // HEADER is the struct's field order: a row whose fields are 1..=12 in declaration
        // order is written as 1..=12 (what serde would write as the header follows).
        let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        w.serialize(numbered_row()).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(text, "1,2,3,4.0,5.0,6.0,7.0,8.0,9.0,10.0,11.0,12.0\n");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The row a checkpoint keeps survives JSON as its progress.csv line, NaN included.
    #[test]
    fn a_kept_row_round_trips_through_json_as_its_line() {
        #[derive(Serialize, Deserialize)]
        struct Kept {
            #[serde(default, with = "as_line")]
            last_row: Option<ProgressRow>,
        }
        let row = ProgressRow {
            ep_return_mean: f64::NAN,
            sps: 0.1 + 0.2,
            ..numbered_row()
        };
        let json = serde_json::to_string(&Kept { last_row: Some(row) }).unwrap();
        assert_eq!(
            json,
            r#"{"last_row":"1,2,3,NaN,5.0,0.30000000000000004,7.0,8.0,9.0,10.0,11.0,12.0"}"#
        );
        let back: Kept = serde_json::from_str(&json).unwrap();
        let back = back.last_row.unwrap();
        assert_eq!(back.to_line().unwrap(), row.to_line().unwrap());
        assert!(back.ep_return_mean.is_nan());
        for json in [r#"{}"#, r#"{"last_row":null}"#] {
            assert!(serde_json::from_str::<Kept>(json).unwrap().last_row.is_none());
        }
        assert!(serde_json::from_str::<Kept>(r#"{"last_row":"1,2"}"#).is_err());
    }

    /// A row the file system refuses halfway (here a file size limit; a full disk does the same)
    /// leaves no part of itself behind, so the next row starts on a line of its own.
    #[test]
    fn a_row_cut_short_is_taken_back_whole() {
        let dir = std::env::temp_dir().join(format!("soap-progress-cut-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("progress.csv");
        let mut log = ProgressLog::open(&dir, "t".into(), 1000, Start::default(), true).unwrap();
        log.record(&numbered_row(), 3e-4).unwrap();
        let before = std::fs::read(&path).unwrap();
        let err = with_file_size_limit(before.len() as u64 + 5, || log.append(&numbered_row()).unwrap_err());
        assert!(format!("{err:#}").contains("nothing of it was kept"), "{err:#}");
        assert_eq!(std::fs::read(&path).unwrap(), before, "the cut row is gone");
        log.record(&numbered_row(), 3e-4).unwrap();
        assert_eq!(read(&path).unwrap().len(), 2);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Runs `f` with writes past `bytes` refused (`RLIMIT_FSIZE`, `SIGXFSZ` ignored so the
    /// write returns `EFBIG` after a short write), then lifts the limit again.
    fn with_file_size_limit<T>(bytes: u64, f: impl FnOnce() -> T) -> T {
        let mut old = libc::rlimit {
            rlim_cur: 0,
            rlim_max: 0,
        };
        // SAFETY: plain libc calls on valid pointers; the limit is put back before returning.
        unsafe {
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            assert_eq!(libc::getrlimit(libc::RLIMIT_FSIZE, &mut old), 0);
            let limit = libc::rlimit {
                rlim_cur: bytes,
                rlim_max: old.rlim_max,
            };
            assert_eq!(libc::setrlimit(libc::RLIMIT_FSIZE, &limit), 0);
        }
        let out = f();
        // SAFETY: as above.
        unsafe {
            assert_eq!(libc::setrlimit(libc::RLIMIT_FSIZE, &old), 0);
        }
        out
    }

    /// A row whose fields are 1, 2, … 12 in declaration order.
    fn numbered_row() -> ProgressRow {
        ProgressRow {
            env_steps: 1,
            updates: 2,
            episodes: 3,
            ep_return_mean: 4.0,
            ep_len_mean: 5.0,
            sps: 6.0,
            losses: LossStats {
                policy_loss: 7.0,
                value_loss: 8.0,
                entropy: 9.0,
                approx_kl: 10.0,
                clipfrac: 11.0,
            },
            explained_variance: 12.0,
        }
    }

    /// progress.csv's columns are a file format (plots, sweeps and users' scripts read them by
    /// name): the header, and how each figure is written, stay as they are.
    #[test]
    fn the_progress_csv_format_is_fixed() {
        assert_eq!(
            HEADER.join(","),
            "env_steps,updates,episodes,ep_return_mean,ep_len_mean,sps,policy_loss,value_loss,entropy,\
             approx_kl,clipfrac,explained_variance"
        );
        let row = ProgressRow {
            ep_return_mean: f64::NAN,
            sps: 1234.5678,
            losses: LossStats {
                policy_loss: -0.012_345_678_9,
                approx_kl: 1e-7,
                ..numbered_row().losses
            },
            ..numbered_row()
        };
        let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        w.serialize(row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        assert_eq!(text, "1,2,3,NaN,5.0,1234.5678,-0.0123456789,8.0,9.0,1e-7,11.0,12.0\n");
        let dir = std::env::temp_dir().join(format!("soap-progress-format-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("progress.csv");
        std::fs::write(&path, format!("{}\n{text}", HEADER.join(","))).unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].losses, row.losses);
        assert_eq!(
            (back[0].sps, back[0].explained_variance),
            (row.sps, row.explained_variance)
        );
        assert!(back[0].ep_return_mean.is_nan());
        // A file with other columns is not read as if it had these.
        std::fs::write(&path, format!("{}\n{text}", HEADER.join(",").replace("sps", "fps"))).unwrap();
        assert!(read(&path).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
