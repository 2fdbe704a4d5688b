//! Evaluation during training (ARCHITECTURE.md, "Evaluation during training"), as
//! Stable-Baselines3's `EvalCallback`: every `--eval-every` env steps (all envs together) the
//! deterministic policy of the weights at the first update boundary at or past the multiple plays
//! `--eval-episodes` episodes on an env of its own, on a background thread, so training never
//! waits for it.
//!
//! Each evaluation is a row of `RUN_DIR/eval.csv` ([`EvalRow`]) and TensorBoard's
//! `eval/mean_reward` and `eval/mean_ep_length` at its env steps; a new best mean return
//! replaces `RUN_DIR/best/` with the checkpoint of that boundary, in the main checkpoint's
//! format (`learner eval --run-dir RUN_DIR/best` plays it).
//!
//! One evaluation runs at a time. A boundary that comes due while one runs waits for it; a
//! later one coming due meanwhile takes the waiting one's place (the replaced one is skipped with
//! a warning), so a slow evaluation never piles up snapshots. An evaluation that fails (its env,
//! its file) is logged and leaves no row; training goes on.
use crate::agent::Agent;
use crate::checkpoint::Snapshot;
use crate::played::frozen_normalizer;
use crate::progress::{read_rows, ProgressLog};
use crate::run_file::{append_no_follow, append_whole, write_atomic};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use soap_common::acting::{evaluate, EvalSummary};
use soap_common::config::TrainConfig;
use soap_common::model::InferenceNet;
use soap_common::normalize::NormStats;
use std::fs::File;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Instant;

/// The evaluation env's seed is the run's seed plus this: apart from the training envs (seeded
/// `seed..seed + n_envs`), and equal to `learner eval`'s default seed for a run of seed 0.
pub const SEED_OFFSET: u64 = 1_000_003;

/// The file of the evaluations' rows, in the run directory.
pub const FILE: &str = "eval.csv";

/// The directory of the best evaluation's checkpoint, in the run directory.
pub const BEST: &str = "best";

/// eval.csv's column names, in order (the field names of [`EvalRow`]).
pub const HEADER: [&str; 9] = [
    "env_steps",
    "updates",
    "mean_reward",
    "std_reward",
    "mean_ep_length",
    "episodes",
    "returns",
    "wall_s",
    "eval_s",
];

/// The seed of every evaluation env of a run of seed `run_seed`: one seed for all evaluations,
/// so they play the same episodes of a deterministic env and `learner eval --seed` replays any.
pub fn seed(run_seed: u64) -> u64 {
    run_seed.wrapping_add(SEED_OFFSET)
}

/// When to evaluate and how long: run options (`--eval-every`, `--eval-episodes`), not part of
/// the config, so a checkpoint is the same with evaluation or without.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EvalOptions {
    /// Env steps (all envs together) between evaluations, above 0.
    pub every: u64,
    /// Episodes per evaluation, above 0 (SB3's `n_eval_episodes`).
    pub episodes: usize,
}

/// One evaluation: a row of eval.csv.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    /// Env steps trained on when the weights were taken.
    pub env_steps: u64,
    /// Updates done then.
    pub updates: u64,
    /// Mean undiscounted return of the episodes (SB3's `mean_reward`).
    pub mean_reward: f64,
    /// Their standard deviation (SB3's `std_reward`).
    pub std_reward: f64,
    /// Mean episode length in agent steps.
    pub mean_ep_length: f64,
    /// Episodes played.
    pub episodes: u64,
    /// Each episode's return, in the order they ended, separated by spaces.
    pub returns: String,
    /// The run's wall-clock seconds (over all its invocations) when the weights were taken.
    pub wall_s: f64,
    /// Seconds the evaluation took.
    pub eval_s: f64,
}

/// The weights of one update boundary and what evaluating them needs, taken on the training
/// thread and handed to the evaluation thread.
pub struct Boundary {
    env_steps: u64,
    updates: u64,
    wall_s: f64,
    policy: InferenceNet,
    /// The run's normalisation statistics at the boundary, frozen for playing.
    normalizer: Option<NormStats>,
    /// The boundary's checkpoint, written as `best/` when the evaluation is a new best.
    checkpoint: Snapshot,
}

impl Boundary {
    /// The weights of `agent` and the checkpoint of `state` (the loop's state at this boundary),
    /// its snapshot taken here (the loop hands over the one it took already).
    #[cfg(test)]
    fn take(agent: &Agent, state: &crate::checkpoint::TrainState) -> Result<Self> {
        Self::with_checkpoint(agent, Snapshot::take(agent, state.clone())?)
    }

    /// The weights of `agent` at the boundary of `checkpoint`, the boundary's snapshot the loop
    /// has taken already (for its periodic checkpoint or the last boundary it keeps).
    pub fn with_checkpoint(agent: &Agent, checkpoint: Snapshot) -> Result<Self> {
        let state = checkpoint.state();
        Ok(Self {
            env_steps: state.env_steps,
            updates: state.updates,
            wall_s: state.wall_s,
            policy: agent.inference()?,
            normalizer: state.normalizer(),
            checkpoint,
        })
    }
}

/// The boundary waiting for the evaluation thread, and whether the run is over.
#[derive(Default)]
struct Slot {
    waiting: Option<Boundary>,
    closed: bool,
}

/// The one-place queue between the training thread and the evaluation thread.
#[derive(Default)]
struct Queue {
    slot: Mutex<Slot>,
    wake: Condvar,
}

impl Queue {
    /// Puts `boundary` in the waiting place; returns the one it replaced.
    fn put(&self, boundary: Boundary) -> Option<Boundary> {
        let replaced = self.lock().waiting.replace(boundary);
        self.wake.notify_one();
        replaced
    }

    /// No more boundaries: the thread evaluates the waiting one, if any, and ends.
    fn close(&self) {
        self.lock().closed = true;
        self.wake.notify_one();
    }

    /// The next boundary to evaluate; `None` once closed and empty.
    fn take(&self) -> Option<Boundary> {
        let mut slot = self.lock();
        loop {
            if let Some(b) = slot.waiting.take() {
                return Some(b);
            }
            if slot.closed {
                return None;
            }
            slot = self.wake.wait(slot).unwrap_or_else(|e| e.into_inner());
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Slot> {
        self.slot.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// The training thread's end: decides when an evaluation is due, hands boundaries over, and
/// writes the finished ones' TensorBoard scalars.
pub struct Evaluator {
    every: u64,
    next_due: u64,
    quiet: bool,
    queue: Arc<Queue>,
    worker: Option<JoinHandle<()>>,
    /// Finished evaluations, with whether each was a new best.
    done: mpsc::Receiver<(EvalRow, bool)>,
}

impl Evaluator {
    /// Opens `run_dir/eval.csv` and starts the evaluation thread. A fresh run (`resumed_at`
    /// `None`) starts a new file; a run resumed from a checkpoint at `resumed_at` env steps keeps
    /// the rows up to it (later ones, written after that checkpoint by a run that then crashed,
    /// are evaluated again) and their best mean return, so `best/` is only replaced by a better
    /// one. `obs_dim` is the env's observation size (for the frozen normaliser).
    pub fn start(
        opts: EvalOptions,
        config: &TrainConfig,
        obs_dim: usize,
        run_dir: &Path,
        resumed_at: Option<u64>,
        quiet: bool,
    ) -> Result<Self> {
        let path = run_dir.join(FILE);
        let kept: Vec<EvalRow> = match resumed_at {
            Some(at) if path.exists() => read_rows::<EvalRow>(&path, &HEADER)?
                .into_iter()
                .filter(|r| r.env_steps <= at)
                .collect(),
            _ => Vec::new(),
        };
        let best = kept.iter().map(|r| r.mean_reward).reduce(f64::max);
        let mut start = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        start.write_record(HEADER).context("cannot write eval.csv")?;
        for row in &kept {
            start.serialize(row).context("cannot write eval.csv")?;
        }
        write_atomic(&path, &start.into_inner().context("cannot write eval.csv")?)?;
        let (send, done) = mpsc::channel();
        let worker = Worker {
            env: config.env.clone(),
            episodes: opts.episodes,
            seed: seed(config.seed),
            obs_dim,
            gamma: config.ppo.gamma,
            best_dir: run_dir.join(BEST),
            file: append_no_follow(&path)?,
            best,
            done: send,
        };
        let queue = Arc::new(Queue::default());
        let theirs = Arc::clone(&queue);
        let worker = std::thread::Builder::new()
            .name("learner-eval".into())
            .spawn(move || worker.run(&theirs))
            .context("cannot start the evaluation thread")?;
        let every = opts.every;
        Ok(Self {
            every,
            next_due: next_multiple(resumed_at.unwrap_or(0), every),
            quiet,
            queue,
            worker: Some(worker),
            done,
        })
    }

    /// Whether the boundary at `env_steps` is due for an evaluation.
    pub fn due(&self, env_steps: u64) -> bool {
        env_steps >= self.next_due
    }

    /// Hands `boundary` to the evaluation thread; the next evaluation is due at the next
    /// multiple of `--eval-every` after it.
    pub fn submit(&mut self, boundary: Boundary) {
        self.next_due = next_multiple(boundary.env_steps, self.every);
        if let Some(skipped) = self.queue.put(boundary) {
            tracing::warn!(
                "evaluation at {} env steps skipped: the one before it was still running",
                skipped.env_steps
            );
        }
    }

    /// Writes the TensorBoard scalars (and console line) of every evaluation finished since
    /// the last call.
    pub fn report(&mut self, progress: &mut ProgressLog) {
        for (row, best) in self.done.try_iter() {
            let scalars = [
                ("eval/mean_reward", row.mean_reward as f32),
                ("eval/mean_ep_length", row.mean_ep_length as f32),
            ];
            if let Err(e) = progress.scalars(row.env_steps, &scalars) {
                tracing::warn!("evaluation at {} env steps: {e:#}", row.env_steps);
            }
            if !self.quiet {
                tracing::info!(
                    "eval at {} env steps: return {:.4} ± {:.4} over {} episodes (length {:.1}){}",
                    row.env_steps,
                    row.mean_reward,
                    row.std_reward,
                    row.episodes,
                    row.mean_ep_length,
                    if best { ", a new best" } else { "" }
                );
            }
        }
    }

    /// Waits for the evaluation running and the one waiting, then reports them (into
    /// `progress` when the run has one).
    pub fn finish(&mut self, progress: Option<&mut ProgressLog>) {
        self.join();
        if let Some(progress) = progress {
            self.report(progress);
        }
    }

    fn join(&mut self) {
        self.queue.close();
        if let Some(worker) = self.worker.take() {
            if worker.join().is_err() {
                tracing::warn!("the evaluation thread panicked");
            }
        }
    }
}

impl Drop for Evaluator {
    /// A run leaving early (an error before the loop) still ends the thread.
    fn drop(&mut self) {
        self.join();
    }
}

/// The first multiple of `every` above `env_steps`.
fn next_multiple(env_steps: u64, every: u64) -> u64 {
    (env_steps / every).saturating_add(1).saturating_mul(every)
}

/// The evaluation thread: plays each boundary's policy, writes its row and, for a new best, its
/// checkpoint.
struct Worker {
    env: String,
    episodes: usize,
    seed: u64,
    obs_dim: usize,
    gamma: f64,
    best_dir: PathBuf,
    /// eval.csv, opened to append.
    file: File,
    /// The best mean return so far.
    best: Option<f64>,
    done: mpsc::Sender<(EvalRow, bool)>,
}

impl Worker {
    fn run(mut self, queue: &Queue) {
        while let Some(boundary) = queue.take() {
            self.evaluate(boundary);
        }
    }

    fn evaluate(&mut self, b: Boundary) {
        let started = Instant::now();
        let normalizer = b
            .normalizer
            .as_ref()
            .map(|stats| frozen_normalizer(stats, self.obs_dim, self.gamma));
        // An env that panics (a bug in it) is a failed evaluation too, not a dead thread.
        let played = std::panic::catch_unwind(AssertUnwindSafe(|| {
            evaluate(&self.env, &b.policy, normalizer.as_ref(), self.episodes, self.seed)
        }));
        let episodes = match played {
            Ok(Ok(episodes)) => episodes,
            Ok(Err(e)) => {
                let e = anyhow::Error::from(e);
                tracing::warn!("evaluation at {} env steps failed, no row written: {e:#}", b.env_steps);
                return;
            }
            Err(_) => {
                tracing::warn!("evaluation at {} env steps panicked, no row written", b.env_steps);
                return;
            }
        };
        let summary = EvalSummary::of(&episodes);
        let returns: Vec<String> = episodes.iter().map(|e| e.ret.to_string()).collect();
        let row = EvalRow {
            env_steps: b.env_steps,
            updates: b.updates,
            mean_reward: summary.mean_return,
            std_reward: summary.std_return,
            mean_ep_length: summary.mean_len,
            episodes: episodes.len() as u64,
            returns: returns.join(" "),
            wall_s: b.wall_s,
            eval_s: started.elapsed().as_secs_f64(),
        };
        let new_best = self.best.is_none_or(|best| row.mean_reward > best);
        if new_best {
            match b.checkpoint.write(&self.best_dir) {
                Ok(()) => self.best = Some(row.mean_reward),
                Err(e) => tracing::warn!(
                    "evaluation at {} env steps: cannot write {}: {e:#}",
                    b.env_steps,
                    self.best_dir.display()
                ),
            }
        }
        if let Err(e) = row_line(&row).and_then(|line| append_whole(&mut self.file, &line)) {
            tracing::warn!("evaluation at {} env steps: cannot write {FILE}: {e:#}", b.env_steps);
            return;
        }
        // The training thread may be gone already (an error path); the row is in the file.
        let _ = self.done.send((row, new_best));
    }
}

/// `row` as eval.csv holds it, newline last.
fn row_line(row: &EvalRow) -> Result<Vec<u8>> {
    let mut line = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
    line.serialize(row).context("cannot format an eval row")?;
    line.into_inner().context("cannot format an eval row")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::checkpoint::{SourceState, TrainState};
    use rand::SeedableRng;
    use soap_common::config::ConfigLayers;
    use soap_envs::{make_env, Environment};

    /// A corridor-l3 agent and the state of its boundary at 64 env steps.
    fn corridor_boundary() -> (TrainConfig, usize, Agent, TrainState) {
        let config = ConfigLayers::new().flag("env", "corridor-l3").build().unwrap();
        let probe = make_env(&config.env).unwrap();
        let agent = Agent::new(&config, probe.observation_space(), probe.action_space(), None).unwrap();
        let state = TrainState {
            config: config.clone(),
            updates: 1,
            version: 1,
            wall_s: 0.5,
            adam_step: 0,
            updater_rng: rand_chacha::ChaCha8Rng::seed_from_u64(0),
            env_steps: 64,
            stats: Default::default(),
            source: SourceState::Actors { normalizer: None },
            last_row: None,
            time: Default::default(),
        };
        (config, probe.observation_space().raw_dim(), agent, state)
    }

    /// A boundary due while another waits takes its place; closing lets the waiting one out
    /// first, then ends.
    #[test]
    fn the_queue_keeps_one_waiting_boundary_the_newest() {
        let (_, _, agent, mut state) = corridor_boundary();
        let queue = Queue::default();
        assert!(queue.put(Boundary::take(&agent, &state).unwrap()).is_none());
        state.env_steps = 128;
        let replaced = queue
            .put(Boundary::take(&agent, &state).unwrap())
            .expect("one was waiting");
        assert_eq!(replaced.env_steps, 64);
        queue.close();
        assert_eq!(queue.take().map(|b| b.env_steps), Some(128));
        assert!(queue.take().is_none(), "closed and empty");
    }

    /// An evaluation env that cannot be made leaves no row and no best checkpoint, and the
    /// evaluator still ends; a working one writes both.
    #[test]
    fn a_failing_evaluation_writes_nothing_and_a_working_one_a_row_and_best() {
        let (config, obs_dim, agent, state) = corridor_boundary();
        let opts = EvalOptions { every: 64, episodes: 2 };
        let dir = std::env::temp_dir().join(format!("soap-eval-fail-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mut broken = config.clone();
        broken.env = "corridor-l0".into();
        for (config, rows) in [(&broken, 0), (&config, 1)] {
            let mut evaluator = Evaluator::start(opts, config, obs_dim, &dir, None, true).unwrap();
            assert!(!evaluator.due(63) && evaluator.due(64));
            evaluator.submit(Boundary::take(&agent, &state).unwrap());
            assert!(!evaluator.due(127), "the next one is due at 128");
            evaluator.finish(None);
            let written: Vec<EvalRow> = read_rows(&dir.join(FILE), &HEADER).unwrap();
            assert_eq!(written.len(), rows, "{}", config.env);
            assert_eq!(dir.join(BEST).join("checkpoint").exists(), rows == 1);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn evaluations_come_due_at_the_first_boundary_past_each_multiple() {
        assert_eq!(next_multiple(0, 1000), 1000);
        assert_eq!(next_multiple(999, 1000), 1000);
        assert_eq!(next_multiple(1000, 1000), 2000);
        // A boundary past several multiples takes one evaluation for all of them.
        assert_eq!(next_multiple(3500, 1000), 4000);
        assert_eq!(next_multiple(u64::MAX - 1, 1000), u64::MAX);
    }

    /// The header is the row's field order, and a row reads back as written.
    #[test]
    fn an_eval_row_round_trips_through_its_line() {
        let row = EvalRow {
            env_steps: 2048,
            updates: 8,
            mean_reward: 0.2,
            std_reward: 0.9797958971132712,
            mean_ep_length: 11.4,
            episodes: 5,
            returns: "1 -1 1 -1 1".into(),
            wall_s: 3.25,
            eval_s: 0.001,
        };
        let dir = std::env::temp_dir().join(format!("soap-eval-row-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(FILE);
        let mut bytes = HEADER.join(",").into_bytes();
        bytes.push(b'\n');
        bytes.extend(row_line(&row).unwrap());
        // A torn last row is dropped.
        bytes.extend_from_slice(b"4096,16,0.5");
        std::fs::write(&path, &bytes).unwrap();
        assert_eq!(read_rows::<EvalRow>(&path, &HEADER).unwrap(), vec![row.clone()]);
        let mut named = csv::Writer::from_writer(Vec::new());
        named.serialize(&row).unwrap();
        let named = String::from_utf8(named.into_inner().unwrap()).unwrap();
        assert_eq!(
            named.lines().next(),
            Some(HEADER.join(",").as_str()),
            "HEADER is the field order"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
