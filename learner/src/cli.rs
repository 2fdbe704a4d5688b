//! Command line of the `learner` binary: the training flags ([`TrainArgs`]) and the
//! subcommands beside training (status, eval, and the experiment tools of soap-lab).
use clap::{Parser, Subcommand};
use soap_lab::cli::{InspectArgs, PlotArgs, SweepArgs};
use soap_train::cli::TrainArgs;
use std::path::PathBuf;

/// Train option-based memory agents (SOAP, PPOEM, PPOC, DAC) or PPO.
///
/// Without --listen, acting runs in-process. With --listen, actors (`actor --connect URL`, or
/// --local-actors N started by the learner) step the environments and stream trajectories. Hyperparameters default to the paper's
/// (SB3 defaults plus per-environment settings) and can be changed with --config and --set.
#[derive(Debug, Parser)]
#[command(name = "learner", version, args_conflicts_with_subcommands = true)]
pub struct Cli {
    /// `learner status --connect URL`: query a running learner.
    #[command(subcommand)]
    pub command: Option<Command>,
    // The flags of a training run, in the order `--help` lists them.
    #[command(flatten)]
    pub train: TrainArgs,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print a running learner's Status (a table, or JSON with --json).
    Status(StatusArgs),
    /// Play a run's checkpoint with the deterministic policy (ARCHITECTURE.md, "Deterministic evaluation").
    Eval(EvalArgs),
    /// Write a run's acting policy as an ONNX graph (ARCHITECTURE.md, "Exporting a policy").
    Export(ExportArgs),
    /// Tabulate what each option of a run's checkpoint does at each observation (docs/results/soap-seed-search.md,
    /// "Why seeds miss").
    Inspect(InspectArgs),
    /// Run a grid of training runs from a spec file, then write its table and figures.
    Sweep(SweepArgs),
    /// Draw the learning curves of run directories into a PNG.
    Plot(PlotArgs),
}

/// `learner eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The run directory whose checkpoint to evaluate.
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// Episodes to play.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub episodes: u64,
    /// Seed of the evaluation env's first reset.
    #[arg(long, default_value_t = 1_000_003)]
    pub seed: u64,
    /// Write a video of each episode into this directory (`episode-000.mp4`, …; a PNG strip for
    /// the corridor), one picture per agent step; needs ffmpeg.
    #[arg(long, value_name = "DIR")]
    pub video: Option<PathBuf>,
    /// Record only the first K episodes [default: every episode played].
    #[arg(long, value_name = "K", requires = "video", value_parser = clap::value_parser!(u64).range(1..))]
    pub video_episodes: Option<u64>,
    /// Frames a second of the videos.
    #[arg(long, default_value_t = 30, requires = "video", value_parser = clap::value_parser!(u32).range(1..=240))]
    pub video_fps: u32,
}

/// `learner export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The run directory whose checkpoint to export.
    #[arg(long, value_name = "DIR")]
    pub run_dir: PathBuf,
    /// The format to write (ONNX is the only one).
    #[arg(long, value_enum, default_value_t = ExportFormat::Onnx)]
    pub format: ExportFormat,
    /// Where to write the graph [default: DIR/policy.onnx].
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Also play the deterministic policy and write what our own inference computed at every
    /// step (safetensors: obs, episode_start, state, the graph's outputs), to check the graph in
    /// another runtime.
    #[arg(long, value_name = "FILE")]
    pub reference: Option<PathBuf>,
    /// Steps of the reference trajectory.
    #[arg(long, default_value_t = 500, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    pub reference_steps: u64,
    /// Seed of the reference env's first reset.
    #[arg(long, default_value_t = 1_000_003)]
    pub seed: u64,
}

/// Formats `learner export` writes.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum ExportFormat {
    /// An ONNX model (opset 17).
    Onnx,
}

/// `learner status`.
#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    /// The learner, e.g. http://127.0.0.1:50051.
    #[arg(long, value_name = "URL")]
    pub connect: String,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Token, when the learner protects its status (prefer SOAP_TOKEN or --token-file).
    #[arg(long, env = "SOAP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Read the token from this file (its first line).
    #[arg(long, value_name = "PATH")]
    pub token_file: Option<PathBuf>,
    /// CA certificate (PEM) to verify a TLS learner (https:// URL).
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
}
