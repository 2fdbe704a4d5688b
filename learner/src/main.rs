//! `learner`: parse flags, set up the thread pool, train, print the result.
use clap::Parser;
use soap_learner::cli::Cli;
use soap_learner::train_local::{self, RunOptions};
use std::process::ExitCode;

/// candle allocates a fresh buffer for every op of every minibatch; mimalloc serves these
/// small, short-lived allocations faster than the system allocator.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    // candle is fastest here single-threaded (DESIGN §11); must happen before its pool starts.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    let cli = Cli::parse();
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
    let run_dir = cli.resume.clone().or(cli.run_dir.clone()).unwrap_or_else(|| {
        format!("runs/{}-{}-s{}", config.env, config.algo, config.seed).into()
    });
    let opts = RunOptions { run_dir, resume: cli.resume.is_some(), stop_at: cli.stop_at, quiet: cli.quiet };
    match train_local::run(&config, &opts) {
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
