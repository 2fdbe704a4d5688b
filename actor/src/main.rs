//! `actor`: steps K environments with batched inference and online ζ tracking.
//!
//! Until the learner's gRPC/shared-memory service exists, the actor runs standalone: it builds
//! the option policy from a seed, collects rollouts with the same acting loop the learner uses
//! in-process ([`soap_common::acting::Collector`]) and reports acting throughput, which is the
//! actor-side cost a distributed run pays per environment step.
use anyhow::{Context, Result};
use clap::Parser;
use soap_common::acting::Collector;
use soap_common::candle_nn::VarMap;
use soap_common::env::{make_env, Environment};
use soap_common::model::{InferenceNet, OptionPolicy, PolicySpec};
use soap_common::trajectory::Rollout;
use std::time::Instant;

/// Same allocator as the learner, so acting throughput is measured as a real actor runs.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Step environments with a freshly initialised option policy and report steps/s.
#[derive(Debug, Parser)]
#[command(name = "actor", version)]
struct Cli {
    /// Environment id: corridor-l{L} or CartPole-v1.
    #[arg(long, default_value = "corridor-l20")]
    env: String,
    /// Environments stepped together (batched inference).
    #[arg(long, default_value_t = 8)]
    envs: usize,
    /// Options n of the policy (1 = no transition model, as PPO).
    #[arg(long, default_value_t = 4)]
    options: usize,
    /// Steps per environment per rollout chunk.
    #[arg(long, default_value_t = 64)]
    chunk: usize,
    /// Total environment steps to take (all envs).
    #[arg(long, default_value_t = 100_000)]
    steps: u64,
    /// Seed of parameters, environments and sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let probe = make_env(&cli.env)?;
    let mut spec = PolicySpec::new(cli.options.max(1), probe.observation_space(), probe.action_space());
    spec.with_transition = cli.options > 1;
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, cli.seed).context("cannot build the policy")?;
    let policy = InferenceNet::from_varmap(&spec, &varmap)?;
    let mut collector = Collector::new(&cli.env, cli.envs, spec.n_options, cli.seed)?;
    let mut rollout = Rollout::new(collector.shape(cli.chunk));
    let started = Instant::now();
    while collector.env_steps() < cli.steps {
        collector.collect(&policy, &mut rollout)?;
    }
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{}: {} envs x {} options: {} env steps in {:.2} s = {:.0} env steps/s ({} episodes)",
        cli.env,
        cli.envs,
        spec.n_options,
        collector.env_steps(),
        secs,
        collector.env_steps() as f64 / secs,
        collector.stats().total()
    );
    Ok(())
}
