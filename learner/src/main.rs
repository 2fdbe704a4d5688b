//! `learner`: parse flags, set up the thread pool, train, print the result.
use clap::Parser;
use soap_learner::cli::{Cli, Command};
use soap_learner::serve::{self, ServeOptions};
use soap_learner::train_local::{self, RunOptions};
use std::process::ExitCode;
use std::time::Duration;

/// candle allocates a fresh buffer for every op of every minibatch; mimalloc serves these
/// small, short-lived allocations faster than the system allocator.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    // candle is fastest here single-threaded (DESIGN §11); must happen before its pool starts.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    soap_common::logging::init();
    let cli = Cli::parse();
    if let Some(command) = &cli.command {
        let result = match command {
            Command::Status(args) => soap_learner::status_cli::run(args),
            Command::Eval(args) => soap_learner::evaluate_cli::run(args),
        };
        return match result {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("error: {e:#}");
                ExitCode::FAILURE
            }
        };
    }
    let config = match &cli.resume {
        Some(dir) => match train_local::resume_config(dir, cli.total_steps) {
            Ok(c) => c,
            Err(e) => return usage_error(&format!("{e:#}")),
        },
        None => match cli.train_config() {
            Ok(c) => c,
            Err(e) => return usage_error(&e.to_string()),
        },
    };
    if cli.print_config {
        match toml::to_string(&config) {
            Ok(s) => print!("{s}"),
            Err(e) => return usage_error(&e.to_string()),
        }
        return ExitCode::SUCCESS;
    }
    let run_dir = cli
        .resume
        .clone()
        .or(cli.run_dir.clone())
        .unwrap_or_else(|| format!("runs/{}-{}-s{}", config.env, config.algo, config.seed).into());
    let resume = cli.resume.is_some();
    let result = match cli.listen {
        Some(listen) => {
            if !(cli.budget_slack >= 1.0 && cli.budget_slack.is_finite()) {
                return usage_error("--budget-slack must be a number >= 1");
            }
            if !(cli.actor_timeout > 0.0 && cli.actor_timeout.is_finite()) {
                return usage_error("--actor-timeout must be a positive number of seconds");
            }
            let security = match cli.serve_security(listen) {
                Ok(s) => s,
                Err(e) => return usage_error(&e),
            };
            let opts = ServeOptions {
                listen,
                run_dir,
                resume,
                sync: !cli.async_mode,
                max_policy_lag: cli.max_policy_lag,
                budget_slack: cli.budget_slack,
                local_actors: cli.local_actors,
                actor_envs: cli.actor_envs,
                token: security.token,
                status_needs_token: security.status_needs_token,
                shm: !cli.no_shm,
                actor_timeout: Duration::from_secs_f64(cli.actor_timeout),
                checkpoint_every: cli.checkpoint_every,
                max_chunk_bytes: cli.max_chunk_mib << 20,
                // Async: a short queue keeps chunks fresh (every queued chunk ages while it
                // waits); sync: room for one version's chunks from many actors.
                queue_chunks: if cli.async_mode { 4 } else { 64 },
                tls: cli.tls_cert.clone().zip(cli.tls_key.clone()),
                stop_at: cli.stop_at,
                quiet: cli.quiet,
            };
            serve::serve(&config, &opts)
        }
        None if cli.local_actors > 0 => return usage_error("--local-actors needs --listen ADDR"),
        None => train_local::run(
            &config,
            &RunOptions {
                run_dir,
                resume,
                stop_at: cli.stop_at,
                quiet: cli.quiet,
            },
        ),
    };
    match result {
        Ok(summary) => {
            println!("{}", summary.line());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Bad input: one line naming the problem, exit code 2 (the convention clap also uses).
fn usage_error(msg: &str) -> ExitCode {
    eprintln!("error: {}", msg.replace('\n', " "));
    ExitCode::from(2)
}
