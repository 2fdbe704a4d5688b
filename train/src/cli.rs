//! The training flags of the `learner` binary: flags → validated [`TrainConfig`] (stage one of the
//! two-stage configuration; [`crate::run`] builds the runtime objects).
use crate::engine::Backend;
use crate::evaluation::EvalOptions;
use clap::Parser;
use soap_common::config::{ConfigError, ConfigLayers, TrainConfig};
use soap_common::model::DeviceChoice;
use std::net::SocketAddr;
use std::path::PathBuf;

/// The flags of a training run (`learner` without a subcommand): the config layers, where the
/// run lives and how it acts, serves and stops. A `Parser` of its own too, so a sweep plans a
/// run from the flags `learner` would get.
#[derive(Debug, Parser)]
#[command(name = "learner")]
pub struct TrainArgs {
    /// Environment id: corridor-l{L} (L >= 1), CartPole-v1, a MuJoCo v5 id (HalfCheetah-v5, ...)
    /// or gym:ID, any gymnasium env (gym:LunarLander-v3; make kwargs from --set env.kwargs.K=V).
    #[arg(long)]
    pub env: Option<String>,
    /// Python module to import before making a gym:ID env (one that registers ids on import:
    /// popgym, minigrid); repeatable. Kept in the run's config, so actors import it too.
    #[arg(long = "gym-import", value_name = "MODULE")]
    pub gym_imports: Vec<String>,
    /// The Python venv whose packages gym:ID envs use (default: SOAP_PYTHON_VENV, VIRTUAL_ENV,
    /// else the venv `make` builds); local actors inherit it.
    #[arg(long, value_name = "DIR", env = "SOAP_PYTHON_VENV")]
    pub python_venv: Option<PathBuf>,
    /// Algorithm: soap, ppoem, ppo, ppoc or dac.
    #[arg(long)]
    pub algo: Option<String>,
    /// Environment steps to train for (default: the paper's budget for the env).
    #[arg(long)]
    pub total_steps: Option<u64>,
    /// Seed of parameters, environments and sampling.
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML or YAML file with any config keys (env, algo, seed, total_steps, [ppo], [options]).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override one config key, e.g. --set ppo.n_steps=128 --set ppo.learning_rate=lin_3e-4.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Where progress.csv, summary.json and the checkpoint go (default runs/ENV-ALGO-sSEED).
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Continue the run in DIR from its checkpoint (config comes from the checkpoint; only
    /// --total-steps may change).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["env", "algo", "seed", "config", "sets", "gym_imports"])]
    pub resume: Option<PathBuf>,
    /// Stop (with a checkpoint) once this many env steps are done, as if interrupted; the
    /// schedules still run over --total-steps.
    #[arg(long, value_name = "STEPS")]
    pub stop_at: Option<u64>,
    /// Threads for the learner's minibatch steps (default: every available core). With the
    /// seed, this fixes the parameters: gradients are summed over per-thread slices in order.
    /// On Atari also the rayon pool (the acting NatureCNN, candle's GEMMs), whatever RAYON_NUM_THREADS says.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub threads: Option<u16>,
    /// Lanes of in-process acting: groups of envs, each stepped, with its forward passes, on a
    /// thread of its own (default: --threads; 1 steps every env on the training thread). A
    /// rollout is the same bits in any number of lanes; a run that normalises observations
    /// acts in one.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    pub acting_lanes: Option<u16>,
    /// Env host processes of in-process acting on a `gym:` env: Python processes of their own,
    /// one per acting lane, so that the lanes step their envs in parallel rather than in turns
    /// in this process's interpreter; the same bits either way (default: one per lane on an
    /// Atari game, none otherwise; 0 or 1: every env in this process).
    #[arg(long, value_name = "N")]
    pub env_hosts: Option<u16>,
    /// Minibatch-step implementation: fast (hand-written, threaded) or candle (autograd, the reference).
    #[arg(long, value_enum, default_value_t = Backend::Fast)]
    pub backend: Backend,
    /// Device of the learner's candle model: cpu, or cuda / cuda:N in a build with
    /// `--features cuda` (the model then trains on candle; actors act on the CPU).
    #[arg(long, value_name = "DEVICE", default_value = "cpu")]
    pub device: DeviceChoice,
    /// Print the effective config as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
    /// No console progress lines.
    #[arg(long)]
    pub quiet: bool,
    /// Serve actors on this address (e.g. 0.0.0.0:50051; port 0 picks one, written to
    /// RUN_DIR/listen.addr).
    #[arg(long, value_name = "ADDR")]
    pub listen: Option<SocketAddr>,
    /// Synchronous mode (default): each update uses exactly n_steps × n_envs steps of the
    /// current weights; reproduces single-process training.
    #[arg(long, conflicts_with = "async_mode")]
    pub sync: bool,
    /// Asynchronous mode: actors never wait; chunks older than --max-policy-lag are dropped.
    #[arg(long = "async")]
    pub async_mode: bool,
    /// Async mode: most versions a chunk's weights may be behind the learner's.
    #[arg(long, value_name = "K", default_value_t = 4)]
    pub max_policy_lag: u64,
    /// Async mode: each actor may send this multiple of its fair share of an update per
    /// weights version (1 = no chunk goes stale; more lets fast actors cover for slow ones).
    #[arg(long, value_name = "X", default_value_t = 1.0)]
    pub budget_slack: f64,
    /// Start N actor processes on this host (shared memory unless --no-shm).
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub local_actors: usize,
    /// Envs per local actor (default: ppo.n_envs / N).
    #[arg(long, value_name = "K")]
    pub actor_envs: Option<usize>,
    /// Shared token every actor call must carry (`authorization: Bearer TOKEN`); at least 16
    /// characters. Prefer SOAP_TOKEN or --token-file: argv is visible to every local user.
    #[arg(long, env = "SOAP_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Read the shared token from this file (its first line).
    #[arg(long, value_name = "PATH")]
    pub token_file: Option<PathBuf>,
    /// Serve a non-loopback --listen address without a token (anyone who reaches the port
    /// can join the run and read its status).
    #[arg(long)]
    pub insecure: bool,
    /// Answer Status without the token (by default a learner with a token protects it).
    #[arg(long)]
    pub public_status: bool,
    /// Serve gRPC only (no iceoryx2 shared memory).
    #[arg(long)]
    pub no_shm: bool,
    /// Seconds of silence after which an actor is lost and its envs are free.
    #[arg(long, value_name = "SECS", default_value_t = 5.0)]
    pub actor_timeout: f64,
    /// Synchronous runs: seconds after a version is published (or an actor got its slots)
    /// within which every slot's chunk must arrive; an actor that heartbeats but sends none (a
    /// hung env) then loses its slots to the others.
    #[arg(long, value_name = "SECS", default_value_t = 600.0)]
    pub chunk_timeout: f64,
    /// Checkpoint every this many updates (and always at the end); 0 = only at the end.
    #[arg(long, value_name = "UPDATES", default_value_t = 20)]
    pub checkpoint_every: u64,
    /// Evaluate the deterministic policy every this many env steps (all envs together), at the
    /// first update boundary at or past each multiple, on a background thread: a row of
    /// RUN_DIR/eval.csv, TensorBoard's eval/*, and RUN_DIR/best/ for a new best; 0 = never.
    #[arg(long, value_name = "STEPS", default_value_t = 0)]
    pub eval_every: u64,
    /// Episodes per evaluation (--eval-every); the env is seeded with the run's seed + 1000003.
    #[arg(long, value_name = "K", default_value_t = 5, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub eval_episodes: u64,
    /// Largest trajectory chunk accepted, in MiB (gRPC decoding limit and shm payloads).
    #[arg(long, value_name = "MIB", default_value_t = 16)]
    pub max_chunk_mib: usize,
    /// TLS certificate (PEM) for the gRPC server; needs --tls-key.
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// TLS private key (PEM).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// CA certificate (PEM) the `--local-actors` verify the learner's TLS certificate with
    /// (they connect to https://localhost:PORT). Default: the certificate itself, which serves
    /// for a self-signed one naming localhost.
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub local_actor_ca: Option<PathBuf>,
}

/// What a serving learner's security flags come to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ServeSecurity {
    /// The token every actor call must carry.
    pub token: Option<String>,
    /// Status needs the token too.
    pub status_needs_token: bool,
}

impl TrainArgs {
    /// The token (`--token-file`, `SOAP_TOKEN` or `--token`) and the Status protection of a
    /// learner serving on `listen`. Refuses, with a one-line reason: a non-loopback address
    /// without a token unless `--insecure`, a token shorter than 16 characters and the
    /// docs' example tokens.
    pub fn serve_security(&self, listen: SocketAddr) -> Result<ServeSecurity, String> {
        let token = soap_proto::client::read_token(self.token.as_deref(), self.token_file.as_deref())
            .map_err(|e| e.to_string())?;
        match &token {
            Some(t) => soap_proto::client::check_token_strength(t).map_err(|e| e.to_string())?,
            None if !listen.ip().is_loopback() && !self.insecure => {
                return Err(format!(
                    "--listen {listen} is reachable from other hosts: set a token (SOAP_TOKEN or --token-file) or pass --insecure"
                ))
            }
            None => {}
        }
        if token.is_some() && !listen.ip().is_loopback() && self.tls_cert.is_none() {
            // The token travels in clear: anyone on the path can read it and join (or feed)
            // the run. Allowed (a private network), but said once at start.
            tracing::warn!(
                "--listen {listen} without TLS: actors send the run's token in clear over the network; \
                 use --tls-cert/--tls-key unless the network is private"
            );
        }
        Ok(ServeSecurity {
            status_needs_token: token.is_some() && !self.public_status,
            token,
        })
    }

    /// The evaluations during training the flags ask for; `None` without `--eval-every`.
    pub fn eval_options(&self) -> Option<EvalOptions> {
        (self.eval_every > 0).then_some(EvalOptions {
            every: self.eval_every,
            episodes: self.eval_episodes as usize,
        })
    }

    /// Builds the config from the layers the user gave (not used with --resume). With
    /// `--print-config` no Python runs ([`ConfigLayers::without_python`]): printing a config
    /// imports none of the modules it names.
    pub fn train_config(&self) -> Result<TrainConfig, ConfigError> {
        self.layers(self.print_config)
    }

    /// As [`TrainArgs::train_config`], never running Python (sweep planning of a spec's runs).
    pub fn planned_config(&self) -> Result<TrainConfig, ConfigError> {
        self.layers(true)
    }

    fn layers(&self, no_python: bool) -> Result<TrainConfig, ConfigError> {
        let mut layers = ConfigLayers::new();
        if no_python {
            layers = layers.without_python();
        }
        if let Some(path) = &self.config {
            layers = layers.file(path)?;
        }
        for s in &self.sets {
            layers = layers.set(s)?;
        }
        if let Some(env) = &self.env {
            layers = layers.flag("env", env.as_str());
        }
        if !self.gym_imports.is_empty() {
            layers = layers.flag("gym.imports", self.gym_imports.clone());
        }
        if let Some(algo) = &self.algo {
            layers = layers.flag("algo", algo.as_str());
        }
        if let Some(n) = self.total_steps {
            layers = layers.flag("total_steps", n as i64);
        }
        if let Some(s) = self.seed {
            layers = layers.flag("seed", s as i64);
        }
        layers.build()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `learner --env ENV --algo soap --config experiments/presets/FILE`, and the same without it.
    fn with_and_without_preset(file: &str) -> (TrainConfig, TrainConfig) {
        let preset = format!("{}/../experiments/presets/{file}", env!("CARGO_MANIFEST_DIR"));
        let base = ["learner", "--env", "corridor-l20", "--algo", "soap"];
        let with = TrainArgs::try_parse_from(base.iter().copied().chain(["--config", &preset])).unwrap();
        let without = TrainArgs::try_parse_from(base).unwrap().train_config().unwrap();
        assert_eq!(
            (
                without.ppo.n_envs,
                without.ppo.n_steps,
                without.ppo.batch_size,
                without.ppo.n_epochs
            ),
            (1, 64, 256, 10),
            "the paper's corridor settings"
        );
        (with.train_config().unwrap(), without)
    }

    /// The five keys soap-robust.toml sets on top of the paper's corridor settings: 2 envs,
    /// minibatches of 64, 20 epochs, a learning rate decaying linearly from the paper's 3e-4 and
    /// an entropy bonus of 0.003.
    fn soap_robust_keys(want: &mut TrainConfig) {
        want.ppo.n_envs = 2;
        want.ppo.batch_size = 64;
        want.ppo.n_epochs = 20;
        want.ppo.learning_rate = soap_common::optim::Schedule::Linear(3e-4);
        want.ppo.ent_coef = 0.003;
    }

    /// The shipped SOAP preset (experiments/presets/soap-robust.toml, docs/results/soap-seed-search.md) loads
    /// through `--config` and changes exactly the five keys it documents; everything else stays
    /// at the paper's corridor settings (`model.action_head_gain` among them, SB3's 0.01).
    #[test]
    fn soap_robust_preset_changes_only_its_five_keys() {
        let (got, mut want) = with_and_without_preset("soap-robust.toml");
        soap_robust_keys(&mut want);
        assert_eq!(got, want);
    }

    /// The long-corridor preset is the same five keys plus 256-step rollouts.
    #[test]
    fn soap_robust_long_preset_adds_only_longer_rollouts() {
        let (got, mut want) = with_and_without_preset("soap-robust-long.toml");
        soap_robust_keys(&mut want);
        want.ppo.n_steps = 256;
        assert_eq!(got, want);
    }
}
