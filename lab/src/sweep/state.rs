//! What a planned run's directory already holds, which makes a sweep resumable: a run whose
//! `summary.json` reached the planned budget with the planned config is done and skipped; one
//! with a checkpoint (killed, or stopped by SIGTERM) is continued with `--resume`; anything
//! else starts afresh. A directory holding another config is never overwritten.
use super::grid::PlannedRun;
use soap_common::config::TrainConfig;
use soap_train::checkpoint;
use soap_train::summary::Summary;

/// Where a run stands before the sweep (re)starts it.
#[derive(Clone, Debug, PartialEq)]
pub enum RunState {
    /// Finished with the planned config: nothing to do.
    Done(Box<Summary>),
    /// Has a checkpoint short of the budget: `learner --resume DIR`.
    Resume,
    /// Nothing (or nothing usable) yet: a fresh `learner` run.
    Fresh,
    /// The directory holds a run of another config; the message says what to do.
    Conflict(String),
}

impl RunState {
    /// Reads `run.dir`.
    pub fn of(run: &PlannedRun) -> Self {
        let config_path = run.dir.join("config.toml");
        if let Ok(text) = std::fs::read_to_string(&config_path) {
            let held: Option<TrainConfig> = toml::from_str(&text).ok();
            if held.as_ref() != Some(&run.config) {
                return RunState::Conflict(format!(
                    "{} holds a run with another config than the spec's: move it away or pick another --out",
                    run.dir.display()
                ));
            }
        }
        if let Some(summary) = finished_summary(run) {
            return RunState::Done(Box::new(summary));
        }
        if checkpoint::exists(&run.dir) {
            RunState::Resume
        } else {
            RunState::Fresh
        }
    }
}

/// The run's `summary.json` when it is this run's (env, algo, seed, budget) and reached the
/// budget; a summary written by a run stopped early does not count.
pub fn finished_summary(run: &PlannedRun) -> Option<Summary> {
    let text = std::fs::read_to_string(run.dir.join("summary.json")).ok()?;
    let s: Summary = serde_json::from_str(&text).ok()?;
    let c = &run.config;
    let matches = s.env == c.env && s.algo == c.algo.to_string() && s.seed == c.seed && s.total_steps == c.total_steps;
    (matches && s.env_steps >= c.total_steps).then_some(s)
}
