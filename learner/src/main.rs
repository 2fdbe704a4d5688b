//! `learner`: parse flags, set up logging and the thread pool, train, print the result.
mod cli;
mod evaluate_cli;
mod export_cli;
mod status_cli;
mod video;

use clap::Parser;
use cli::{Cli, Command};
use soap_common::config::TrainConfig;
use soap_train::cli::TrainArgs;
use soap_train::engine::default_threads;
use soap_train::run::{self, Acting, RunOptions};
use soap_train::serve::ServeOptions;
use std::process::ExitCode;
use std::time::Duration;

/// candle allocates a fresh buffer for every op of every minibatch; mimalloc serves these
/// small, short-lived allocations faster than the system allocator.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// A problem with what the user asked for: one line, exit code 2 (the convention clap uses).
struct Usage(String);

fn main() -> ExitCode {
    // candle's GEMM threads (it reads RAYON_NUM_THREADS at each matrix product; rayon's pool at
    // its start): one unless the user says otherwise, since candle is fastest single-threaded at
    // MLP sizes; a training run on Atari raises it once its config is known (`rayon_threads`).
    let user_threads = std::env::var_os("RAYON_NUM_THREADS").is_some();
    if !user_threads {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    soap_train::logging::init();
    let cli = Cli::parse();
    // Read by the gymnasium bridge here and by the actors this learner starts.
    if let Some(dir) = &cli.train.python_venv {
        std::env::set_var("SOAP_PYTHON_VENV", dir);
    }
    if let Some(command) = &cli.command {
        let result = match command {
            Command::Status(args) => status_cli::run(args),
            Command::Eval(args) => evaluate_cli::run(args),
            Command::Export(args) => export_cli::run(args),
            Command::Inspect(args) => soap_lab::inspect_cli::run(args),
            Command::Sweep(args) => return sweep(args),
            Command::Plot(args) => match soap_lab::plot::run(args) {
                Err(soap_lab::plot::PlotError::Input(msg)) => return usage_error(&msg),
                other => other.map_err(anyhow::Error::from),
            },
        };
        return finish(result.map(|()| None));
    }
    let cli = cli.train;
    let (config, opts, acting) = match plan(&cli) {
        Ok(p) => p,
        Err(Usage(msg)) => return usage_error(&msg),
    };
    if !user_threads || is_atari(&config) {
        // Still one thread here: nothing has started rayon, tokio or an env. On Atari `--threads`
        // sizes the pool whatever the environment says (a blanket RAYON_NUM_THREADS=1 is meant
        // for the small MLPs' candle path).
        std::env::set_var("RAYON_NUM_THREADS", rayon_threads(&config, &opts).to_string());
    }
    if cli.print_config {
        return match toml::to_string(&config) {
            Ok(s) => {
                print!("{s}");
                ExitCode::SUCCESS
            }
            Err(e) => usage_error(&e.to_string()),
        };
    }
    if matches!(acting, Acting::InProcess) {
        // Started here, on the main thread: a host lives as long as the thread that started it.
        let hosts = env_hosts(&cli, &config, &opts);
        if let Err(e) = soap_envs::gym::host_envs(hosts) {
            return finish(Err(anyhow::anyhow!("cannot start {hosts} env host processes: {e}")));
        }
    }
    let result = run::run(&config, &opts, &acting).map(|summary| Some(summary.line()));
    // Reaped before exiting, so the hosts' CPU time counts as this process's children's.
    let _ = soap_envs::gym::host_envs(0);
    finish(result)
}

/// The rayon pool of a training run, which candle's GEMMs and the acting NatureCNN use:
/// `--threads` (default every core) on Atari, whose CNN forward spreads an acting batch over it
/// and whose PPOC, DAC and PPO-LSTM updates run on candle, else one. Neither splits a sum over
/// the threads, so the count does not change a run's bits.
fn rayon_threads(config: &TrainConfig, opts: &RunOptions) -> usize {
    if is_atari(config) {
        opts.threads
    } else {
        1
    }
}

/// Env host processes of in-process acting: `--env-hosts`, else one per acting lane on an Atari
/// game (a normalising run acts in one lane), and none when the venv's interpreter, which the
/// hosts run, is not there.
fn env_hosts(cli: &TrainArgs, config: &TrainConfig, opts: &RunOptions) -> usize {
    let venv_python = soap_envs::gym::python_venv().is_some_and(|v| v.join("bin").join("python").exists());
    let auto = is_atari(config) && !config.ppo.normalize && venv_python;
    cli.env_hosts.map_or(
        if auto {
            opts.acting_lanes.min(config.ppo.n_envs)
        } else {
            0
        },
        usize::from,
    )
}

/// What the flags ask for: the config, how to run it and where acting happens.
fn plan(cli: &TrainArgs) -> Result<(TrainConfig, RunOptions, Acting), Usage> {
    let config = match &cli.resume {
        Some(dir) => run::resume_config(dir, cli.total_steps).map_err(|e| Usage(format!("{e:#}")))?,
        None => cli.train_config().map_err(|e| Usage(e.to_string()))?,
    };
    // A resumed run's `gym:` envs are rebuilt with the checkpoint's imports and kwargs.
    soap_envs::gym::configure(&config.gym);
    let run_dir = cli
        .resume
        .clone()
        .or(cli.run_dir.clone())
        .unwrap_or_else(|| format!("runs/{}-{}-s{}", config.env, config.algo, config.seed).into());
    let opts = RunOptions {
        run_dir,
        resume: cli.resume.is_some(),
        stop_at: cli.stop_at,
        checkpoint_every: cli.checkpoint_every,
        quiet: cli.quiet,
        backend: cli.backend,
        threads: cli.threads.map_or_else(default_threads, usize::from),
        acting_lanes: (cli.acting_lanes.or(cli.threads)).map_or_else(default_threads, usize::from),
        device: cli.device,
        eval: cli.eval_options(),
    };
    if !cli.print_config {
        run::check_run_dir(&opts).map_err(|e| Usage(format!("{e:#}")))?;
        // A GPU that is not there (or a build without CUDA) is refused before the run starts.
        opts.device.open().map_err(|e| Usage(e.to_string()))?;
    }
    let acting = match cli.listen {
        Some(_) => Acting::Actors(Box::new(serve_options(cli)?)),
        None if cli.local_actors > 0 => return Err(Usage("--local-actors needs --listen ADDR".into())),
        None => Acting::InProcess,
    };
    Ok((config, opts, acting))
}

/// Whether the run's env is an Atari game with SB3's Atari preprocessing.
fn is_atari(config: &TrainConfig) -> bool {
    soap_envs::gym::gym_id(&config.env).is_some_and(soap_common::config::is_atari_id) && config.gym.atari != Some(false)
}

/// The serving flags of a `--listen` run, checked.
fn serve_options(cli: &TrainArgs) -> Result<ServeOptions, Usage> {
    let listen = cli.listen.expect("called with --listen");
    if !(cli.budget_slack >= 1.0 && cli.budget_slack.is_finite()) {
        return Err(Usage("--budget-slack must be a number >= 1".into()));
    }
    if !(cli.actor_timeout > 0.0 && cli.actor_timeout.is_finite()) {
        return Err(Usage("--actor-timeout must be a positive number of seconds".into()));
    }
    if !(cli.chunk_timeout > 0.0 && cli.chunk_timeout.is_finite()) {
        return Err(Usage("--chunk-timeout must be a positive number of seconds".into()));
    }
    let security = cli.serve_security(listen).map_err(Usage)?;
    Ok(ServeOptions {
        listen,
        sync: !cli.async_mode,
        max_policy_lag: cli.max_policy_lag,
        budget_slack: cli.budget_slack,
        local_actors: cli.local_actors,
        actor_envs: cli.actor_envs,
        token: security.token,
        status_needs_token: security.status_needs_token,
        shm: !cli.no_shm,
        actor_timeout: Duration::from_secs_f64(cli.actor_timeout),
        chunk_timeout: Duration::from_secs_f64(cli.chunk_timeout),
        max_chunk_bytes: cli.max_chunk_mib << 20,
        // Async: a short queue keeps chunks fresh (every queued chunk ages while it waits);
        // sync: room for one version's chunks from many actors.
        queue_chunks: if cli.async_mode { 4 } else { 64 },
        tls: cli.tls_cert.clone().zip(cli.tls_key.clone()),
        local_actor_ca: cli.local_actor_ca.clone().or_else(|| cli.tls_cert.clone()),
    })
}

/// `learner sweep`: exit 0 when every run finished, 2 for a bad spec, 130 when a signal
/// stopped it, 1 when a run failed (each reported on one line).
fn sweep(args: &soap_lab::cli::SweepArgs) -> ExitCode {
    use soap_lab::sweep::{self, SweepError};
    match sweep::run(args) {
        Err(SweepError::Spec(e)) => usage_error(&e.to_string()),
        Err(SweepError::Other(e)) => finish(Err(e)),
        Ok(outcome) => {
            for f in &outcome.failed {
                eprintln!("error: run {} failed: {}; log: {}", f.name, f.reason, f.log.display());
            }
            if outcome.interrupted {
                eprintln!("sweep: stopped by a signal; run it again to continue");
                ExitCode::from(130)
            } else if outcome.failed.is_empty() {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            }
        }
    }
}

/// Prints the result line (if any) or the error, and picks the exit code.
fn finish(result: anyhow::Result<Option<String>>) -> ExitCode {
    match result {
        Ok(line) => {
            if let Some(line) = line {
                println!("{line}");
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            // The command's answer, not a log line: plain, on stderr, like clap's own errors.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// Bad input: one line naming the problem, exit code 2.
fn usage_error(msg: &str) -> ExitCode {
    eprintln!("error: {}", msg.replace('\n', " "));
    ExitCode::from(2)
}
