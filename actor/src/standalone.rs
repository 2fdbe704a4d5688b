//! `actor` without `--connect`: acting throughput alone. It builds a freshly initialised
//! option policy, collects rollouts with the same loop a connected actor runs
//! ([`soap_common::acting::Collector`]) and reports env steps/s: the actor-side cost a
//! distributed run pays per environment step.
use anyhow::{Context, Result};
use soap_common::acting::{Collector, Lanes};
use soap_common::candle_nn::VarMap;
use soap_common::model::{Features, InferenceNet, OptionPolicy, PolicySpec};
use soap_common::trajectory::Rollout;
use soap_envs::{make_env, Environment};
use std::time::Instant;

/// What to measure.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Environment id (any the learner takes: corridor-l{L}, CartPole-v1, gym:ID, ...).
    #[arg(long, default_value = "corridor-l20")]
    pub env: String,
    /// Options n of the policy (1 = no transition model, as PPO).
    #[arg(long, default_value_t = 4)]
    pub options: usize,
    /// Steps per environment per rollout chunk.
    #[arg(long, default_value_t = 64)]
    pub chunk: usize,
    /// Total environment steps to take (all envs).
    #[arg(long, default_value_t = 100_000)]
    pub steps: u64,
    /// Seed of parameters, environments and sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// Steps `n_envs` envs in `lanes` lanes to `args.steps` and prints the throughput.
pub fn run(args: &BenchArgs, n_envs: usize, lanes: usize) -> Result<()> {
    let probe = make_env(&args.env)?;
    let mut spec = PolicySpec::new(args.options.max(1), probe.observation_space(), probe.action_space());
    spec.with_transition = args.options > 1;
    // Image observations act through CnnPolicy's network, as in a run: NatureCNN, no trunk.
    if let Some(shape) = probe.image_shape() {
        spec.features = Features::NatureCnn { shape };
        spec.pi_hidden.clear();
        spec.vf_hidden.clear();
        spec.transition_hidden.clear();
    }
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, args.seed).context("cannot build the policy")?;
    let policy = InferenceNet::from_varmap(&spec, &varmap)?;
    let mut collector = Collector::new(&args.env, n_envs, spec.n_options, args.seed)?;
    let mut rollout = Rollout::new(collector.shape(args.chunk));
    let mut lanes = Lanes::new(lanes);
    let started = Instant::now();
    while collector.env_steps() < args.steps {
        lanes.collect(&mut collector, &policy, &mut rollout)?;
    }
    let secs = started.elapsed().as_secs_f64();
    println!(
        "{}: {} envs x {} options in {} lanes: {} env steps in {:.2} s = {:.0} env steps/s ({} episodes)",
        args.env,
        n_envs,
        spec.n_options,
        lanes.used(&collector),
        collector.env_steps(),
        secs,
        collector.env_steps() as f64 / secs,
        collector.stats().total()
    );
    Ok(())
}
