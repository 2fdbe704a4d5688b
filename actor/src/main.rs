//! `actor`: steps K environments with batched inference, tracks ζ per env (ARCHITECTURE.md, "What ζ is"; paper eq. 19)
//! and
//! streams fixed-length chunks to a learner (`--connect URL`), applying new weights between
//! chunks. Without `--connect` it measures acting throughput alone.
mod acting;
mod failure;
mod grant;
mod heartbeat;
mod install;
mod kept;
mod link;
mod logging;
mod registration;
mod run_setup;
mod session;
mod slice_envs;
mod standalone;
mod trust;

use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Same allocator as the learner: inference allocates little, but chunks are rebuilt per send.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Step environments for a learner, or measure acting throughput without one.
#[derive(Debug, Parser)]
#[command(name = "actor", version)]
pub struct Cli {
    /// The learner, e.g. http://HOST:50051 (https:// with --tls-ca).
    #[arg(long, value_name = "URL")]
    pub connect: Option<String>,
    /// Environments stepped together (batched inference). Default with --connect: what the
    /// run offers (a synchronous run's free slots, an asynchronous run's env count); without
    /// it, 8.
    #[arg(long)]
    pub envs: Option<usize>,
    /// Lanes of acting: the envs split into N groups, each stepped, with its forward passes, on
    /// a thread of its own (ARCHITECTURE.md, "Acting in lanes"); the chunks are the same bits in
    /// any number. Default 1, for one actor per core (what --local-actors starts).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    pub acting_lanes: u16,
    /// Data plane: shm (same host, iceoryx2), grpc, or auto (shm when the learner's services
    /// are visible from here, else grpc).
    #[arg(long, value_enum, default_value_t = TransportArg::Auto)]
    pub transport: TransportArg,
    /// Shared token of the run (prefer SOAP_TOKEN or --token-file: argv is visible to every
    /// local user).
    #[arg(long, env = "SOAP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Read the shared token from this file (its first line).
    #[arg(long, value_name = "PATH")]
    pub token_file: Option<PathBuf>,
    /// Name shown in the learner's status (default hostname-pid).
    #[arg(long)]
    pub name: Option<String>,
    /// CA certificate (PEM) to verify a TLS learner (an https:// URL).
    #[arg(long, value_name = "FILE")]
    pub tls_ca: Option<PathBuf>,
    /// Python the learner's run may make this actor import or call although the learner is not
    /// verified (no https:// with --tls-ca) nor on loopback: `gym:ID` for an env id, a module
    /// for `gym.imports`, a dotted path for `gym.wrappers`, or '*' for everything. Repeatable.
    #[arg(
        long = "allow-learner-python",
        value_name = "NAME",
        env = "SOAP_ALLOW_LEARNER_PYTHON",
        value_delimiter = ','
    )]
    pub allow_learner_python: Vec<String>,
    /// Treat a learner on a loopback address as unverified too (a machine shared with other
    /// users): its Python runs only with --allow-learner-python.
    #[arg(long)]
    pub distrust_loopback: bool,
    /// Give up after this many seconds without reaching the learner.
    #[arg(long, value_name = "SECS", default_value_t = 120.0)]
    pub give_up_after: f64,
    /// Standalone throughput measurement (without --connect).
    #[command(flatten)]
    pub bench: standalone::BenchArgs,
}

/// `--transport`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TransportArg {
    /// shm if possible, else grpc.
    Auto,
    /// iceoryx2 shared memory (the learner's host only).
    Shm,
    /// gRPC streaming (any host).
    Grpc,
}

/// Envs of the standalone benchmark without --envs.
const BENCH_ENVS: usize = 8;

fn main() -> ExitCode {
    logging::init();
    let cli = Cli::parse();
    if cli.envs == Some(0) {
        return usage_error("--envs must be at least 1");
    }
    let Some(url) = cli.connect.clone() else {
        return match standalone::run(&cli.bench, cli.envs.unwrap_or(BENCH_ENVS), cli.acting_lanes.into()) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                tracing::error!("{e:#}");
                ExitCode::FAILURE
            }
        };
    };
    if !(cli.give_up_after > 0.0 && cli.give_up_after.is_finite()) {
        return usage_error("--give-up-after must be a positive number of seconds");
    }
    if cli.tls_ca.is_some() && !url.starts_with("https://") {
        return usage_error("--tls-ca verifies a TLS learner: connect to an https:// URL");
    }
    let token = match soap_proto::client::read_token(cli.token.as_deref(), cli.token_file.as_deref()) {
        Ok(t) => t,
        Err(e) => return usage_error(&e.to_string()),
    };
    match session::run(&url, &cli, token.as_deref(), Duration::from_secs_f64(cli.give_up_after)) {
        Ok(()) => ExitCode::SUCCESS,
        // The learner's run needs Python this actor does not run for it: as a usage error.
        Err(e) if e.downcast_ref::<trust::Refused>().is_some() => usage_error(&e.to_string()),
        Err(e) => {
            // One line: the cause chain joined, so a supervisor's log shows why at a glance.
            tracing::error!("{}", format!("{e:#}").replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}

/// Bad flags: one line, exit code 2 (as clap's own usage errors).
fn usage_error(msg: &str) -> ExitCode {
    tracing::error!("{msg}");
    ExitCode::from(2)
}
