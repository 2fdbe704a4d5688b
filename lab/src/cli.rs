//! The flags of the experiment subcommands `learner sweep`, `learner plot` and `learner inspect`.
use std::path::PathBuf;

/// `learner sweep` (spec format: README.md, "Experiments").
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// The sweep spec (TOML): envs, algos, seeds, optional total_steps, config (a config file beside the spec), [set] and [grid].
    #[arg(value_name = "SPEC.toml")]
    pub spec: PathBuf,
    /// Runs at a time (default: the available cores).
    #[arg(long, value_name = "N", value_parser = clap::builder::TypedValueParser::map(clap::value_parser!(u16).range(1..), usize::from))]
    pub jobs: Option<usize>,
    /// Output directory: runs/NAME per run, table.md, table.csv, one ENV.png per env.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// No progress line and no table on stdout (events are still logged).
    #[arg(long)]
    pub quiet: bool,
}

/// `learner plot`.
#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// Run directories (each with config.toml and progress.csv); one curve per algorithm.
    #[arg(value_name = "RUN_DIR", required = true)]
    pub run_dirs: Vec<PathBuf>,
    /// The PNG to write.
    #[arg(long, value_name = "FILE.png")]
    pub out: PathBuf,
    /// Width in pixels.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u32).range(64..=8192))]
    pub width: u32,
    /// Height in pixels.
    #[arg(long, default_value_t = 620, value_parser = clap::value_parser!(u32).range(64..=8192))]
    pub height: u32,
    /// Title (default: the runs' env ids).
    #[arg(long)]
    pub title: Option<String>,
    /// Draw the runs' evaluations during training (eval.csv of `--eval-every`: mean reward
    /// with a ± std band) instead of their training curves.
    #[arg(long)]
    pub eval: bool,
}

/// `learner inspect`.
#[derive(Debug, clap::Args)]
pub struct InspectArgs {
    /// The run directory whose checkpoint to inspect (SOAP, PPOEM or PPO over discrete actions).
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// Episodes to play.
    #[arg(long, default_value_t = 400, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub episodes: u64,
    /// Seed of the env's first reset and of the action sampling.
    #[arg(long, default_value_t = 1_000_003)]
    pub seed: u64,
    /// Take the mixture's argmax as `learner eval` does, instead of sampling as in training.
    #[arg(long)]
    pub deterministic: bool,
    /// Observations to print, most visited first (all of them go to inspect.json).
    #[arg(long, default_value_t = 8)]
    pub top: usize,
}
