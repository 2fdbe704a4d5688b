//! A connected actor's life: find the run, choose the transport, register, then act in a loop
//! of (newest weights → collect one chunk → send), until the learner says training is over.
//! When the learner goes away the session ends with a retryable error and [`run`] reconnects
//! with backoff, keeping the environments (and their ζ) when it gets the same env slice back.
use crate::link::Link;
use crate::{Cli, TransportArg};
use anyhow::{anyhow, Context, Result};
use soap_common::acting::Collector;
use soap_common::config::TrainConfig;
use soap_common::env::{make_env, Environment};
use soap_common::model::InferenceNet;
use soap_common::normalize::NormStats;
use soap_common::trajectory::Rollout;
use soap_common::transport::{ShmActor, ShmConfig};
use soap_proto::client::{connect, Client};
use soap_proto::{HeartbeatRequest, RegisterRequest, RunInfo, RunInfoRequest, Transport};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::runtime::Runtime;

/// Largest weights message accepted (a Humanoid network is a few MB).
const MAX_WEIGHTS_BYTES: usize = 256 << 20;
/// Longest wait for room in the learner's shared-memory queue.
const SHM_SEND_TIMEOUT: Duration = Duration::from_secs(10);
/// Heartbeat period; the learner's actor timeout is several of these.
const HEARTBEAT: Duration = Duration::from_secs(1);
/// First and largest pause between reconnection attempts.
const BACKOFF: (Duration, Duration) = (Duration::from_millis(100), Duration::from_secs(5));

/// Why a session ended before the learner finished training (`Ok(())` means it did).
enum Failure {
    /// Retrying cannot help (wrong token, wrong env, unusable config).
    Fatal(anyhow::Error),
    /// The learner went away or refused for now; `progressed` if chunks were accepted.
    Retry { error: anyhow::Error, progressed: bool },
}

fn retry(error: impl Into<anyhow::Error>) -> Failure {
    Failure::Retry {
        error: error.into(),
        progressed: false,
    }
}

/// A gRPC refusal: authentication and argument errors are final, the rest are retried.
fn classify(context: &str, s: tonic::Status) -> Failure {
    use tonic::Code;
    let error = anyhow!("{context}: {} ({:?})", s.message(), s.code());
    match s.code() {
        Code::Unauthenticated | Code::InvalidArgument | Code::PermissionDenied => Failure::Fatal(error),
        _ => retry(error),
    }
}

/// Environments an actor keeps across reconnections to the same run and slice.
struct Kept {
    run_id: String,
    first_env: usize,
    collector: Collector,
}

/// Acts for the learner at `url` until training is over; reconnects with backoff and gives up
/// after `give_up` without progress.
pub fn run(url: &str, cli: &Cli, give_up: Duration) -> Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .thread_name("actor-grpc")
        .build()
        .context("cannot start the tokio runtime")?;
    let tls_ca = match &cli.tls_ca {
        Some(p) => Some(std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?),
        None => None,
    };
    let mut kept = None;
    let mut backoff = BACKOFF.0;
    let mut last_progress = Instant::now();
    loop {
        match session(&rt, url, cli, tls_ca.as_deref(), &mut kept) {
            Ok(()) => return Ok(()),
            Err(Failure::Fatal(e)) => return Err(e),
            Err(Failure::Retry { error, progressed }) => {
                if progressed {
                    backoff = BACKOFF.0;
                    last_progress = Instant::now();
                }
                if last_progress.elapsed() > give_up {
                    return Err(error.context(format!("no progress for {give_up:?}, giving up")));
                }
                eprintln!("actor: {error:#}; reconnecting in {backoff:?}");
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(BACKOFF.1);
            }
        }
    }
}

/// The shm config the learner derived from the same run info.
fn shm_config(info: &RunInfo) -> ShmConfig {
    let mut cfg = ShmConfig::for_run(info.run_id.clone(), info.max_chunk_bytes as usize);
    // Long enough for a learner busy with an update, short enough that a dead learner is
    // noticed and the actor goes back to reconnecting.
    cfg.send_timeout = SHM_SEND_TIMEOUT;
    cfg
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".to_string())
}

fn session(rt: &Runtime, url: &str, cli: &Cli, tls_ca: Option<&[u8]>, kept: &mut Option<Kept>) -> Result<(), Failure> {
    let mut client: Client = rt
        .block_on(connect(url, cli.token.as_deref(), tls_ca, MAX_WEIGHTS_BYTES))
        .map_err(retry)?;
    let info = rt
        .block_on(client.get_run_info(RunInfoRequest {}))
        .map_err(|s| classify("run info", s))?
        .into_inner();
    if info.finished {
        // The learner ended the run while we were away (or it closed our streams to finish).
        return Ok(());
    }
    let env = info
        .env
        .clone()
        .ok_or_else(|| Failure::Fatal(anyhow!("the learner sent no env spec")))?;

    let shm = match cli.transport {
        TransportArg::Grpc => None,
        _ if info.shm_prefix.is_empty() => {
            if cli.transport == TransportArg::Shm {
                return Err(Failure::Fatal(anyhow!(
                    "--transport shm: the learner serves no shared memory (started with --no-shm)"
                )));
            }
            None
        }
        TransportArg::Shm => {
            Some(ShmActor::open(&shm_config(&info)).map_err(|e| Failure::Fatal(anyhow!("--transport shm: {e}")))?)
        }
        TransportArg::Auto => ShmActor::open(&shm_config(&info)).ok(),
    };
    let transport = if shm.is_some() { Transport::Shm } else { Transport::Grpc };
    let name = cli
        .name
        .clone()
        .unwrap_or_else(|| format!("{}-{}", hostname(), std::process::id()));
    let request = RegisterRequest {
        name,
        host: hostname(),
        env_id: env.env_id.clone(),
        n_envs: cli.envs as u32,
        transport: transport as i32,
    };
    let reply = rt
        .block_on(client.register(request))
        .map_err(|s| classify("register", s))?
        .into_inner();
    let fatal = |e: anyhow::Error| Failure::Fatal(e);
    let wire_config = reply
        .config
        .clone()
        .ok_or_else(|| fatal(anyhow!("the learner sent no config")))?;
    let config = TrainConfig::try_from(wire_config).map_err(|e| fatal(anyhow!("the learner's config: {e}")))?;
    let probe = make_env(&config.env).map_err(|e| fatal(e.into()))?;
    let spec = config.policy_spec(probe.observation_space(), probe.action_space());
    let first_env = reply.first_env as usize;

    let reuse = kept
        .as_ref()
        .is_some_and(|k| k.run_id == reply.run_id && k.first_env == first_env);
    if !reuse {
        let mut collector = Collector::slice(&config.env, first_env, cli.envs, spec.n_options, config.seed)
            .map_err(|e| fatal(e.into()))?;
        if config.ppo.normalize {
            collector = collector.normalized(config.ppo.gamma);
        }
        *kept = Some(Kept {
            run_id: reply.run_id.clone(),
            first_env,
            collector,
        });
    }
    let collector = &mut kept.as_mut().expect("set above").collector;
    eprintln!(
        "actor: registered as {} for envs {first_env}..{} of {} over {}",
        reply.actor_id,
        first_env + cli.envs,
        reply.run_id,
        if transport == Transport::Shm { "shm" } else { "grpc" }
    );

    let actor_id = reply.actor_id;
    let mut link = match shm {
        Some(s) => Link::shm(s),
        None => Link::grpc(rt, &client, actor_id),
    };
    let beat = Heartbeat::start(rt, client.clone(), actor_id);
    let mut rollout = Rollout::new(collector.shape(reply.chunk_steps as usize));
    let mut policy: Option<(u64, InferenceNet)> = None;
    let mut last_sent: Option<u64> = None;
    let mut seq = 0u64;
    // Until the learner says otherwise: enough for this actor alone to fill an update.
    let mut per_version = (info.total_envs as usize).div_ceil(cli.envs).max(1);
    let mut sent_on_version = 0usize;
    // What the last report covered: the next report is the data seen since.
    let mut reported: Option<NormStats> = collector
        .normalizer()
        .map(|_| NormStats::new(probe.observation_space().raw_dim()));
    loop {
        // The newest weights; in sync mode, newer than the version of the last chunk sent.
        loop {
            let lost = |error: anyhow::Error| Failure::Retry {
                error,
                progressed: seq > 0,
            };
            if let Some(w) = link.latest_weights().map_err(lost)? {
                if w.finished {
                    return Ok(());
                }
                if w.chunk_budget > 0 {
                    per_version = w.chunk_budget as usize;
                }
                if let (Some(norm), Some(msg)) = (collector.normalizer_mut(), &w.normalizer) {
                    // The run's statistics replace ours; what we saw before is in them.
                    let global = soap_proto::norm::from_wire(msg.clone())
                        .map_err(|e| fatal(anyhow!("normaliser from the learner: {e}")))?;
                    if reported.is_some() && Some(&global) != reported.as_ref() {
                        global.install(norm);
                        reported = Some(global);
                    }
                }
                if policy.as_ref().is_none_or(|(v, _)| *v != w.version) {
                    let tensors = soap_proto::weights::decode(&w.safetensors).map_err(|e| fatal(e.into()))?;
                    let net = InferenceNet::from_tensors(&spec, &tensors)
                        .map_err(|e| fatal(anyhow!("weights do not fit the network: {e}")))?;
                    policy = Some((w.version, net));
                }
            }
            if beat.finished.load(Ordering::SeqCst) {
                return Ok(());
            }
            if let Some(e) = beat.failure.lock().expect("heartbeat lock").take() {
                return Err(lost(anyhow!(e)));
            }
            let ready = match (&policy, last_sent) {
                (None, _) => false,
                (Some((v, _)), Some(sent)) if reply.sync => *v > sent,
                // Async: at most `per_version` chunks on one version (the learner's budget: the
                // connected actors together fill about one update); more would only go stale.
                (Some((v, _)), Some(sent)) => *v > sent || sent_on_version < per_version,
                (Some(_), None) => true,
            };
            if ready {
                break;
            }
            link.wait_weights(rt, Duration::from_millis(20));
        }
        let (version, net) = policy.as_ref().expect("ready implies weights");
        rollout.version = *version;
        collector.collect(net, &mut rollout).map_err(|e| fatal(e.into()))?;
        let mut report = None;
        if let (Some(norm), Some(before)) = (collector.normalizer(), reported.as_mut()) {
            let now = NormStats::of(norm);
            report = now.since(before);
            *before = now;
        }
        let header = soap_proto::chunk::Header {
            actor_id,
            seq,
            first_env,
        };
        let chunk = soap_proto::chunk::encode(&rollout, header, collector.last_raw_reward(), report.as_ref());
        link.send(rt, chunk).map_err(|error| Failure::Retry {
            error,
            progressed: seq > 0,
        })?;
        beat.env_steps.store(collector.env_steps(), Ordering::SeqCst);
        sent_on_version = if last_sent == Some(*version) {
            sent_on_version + 1
        } else {
            1
        };
        last_sent = Some(*version);
        seq += 1;
    }
}

/// The control-plane heartbeat of one session, in a task: reports progress and learns that
/// training is over or that the learner lost this actor.
struct Heartbeat {
    finished: Arc<AtomicBool>,
    failure: Arc<Mutex<Option<String>>>,
    env_steps: Arc<AtomicU64>,
    task: tokio::task::JoinHandle<()>,
}

impl Heartbeat {
    fn start(rt: &Runtime, mut client: Client, actor_id: u64) -> Self {
        let finished = Arc::new(AtomicBool::new(false));
        let failure = Arc::new(Mutex::new(None));
        let env_steps = Arc::new(AtomicU64::new(0));
        let (f, e, steps) = (Arc::clone(&finished), Arc::clone(&failure), Arc::clone(&env_steps));
        let task = rt.spawn(async move {
            loop {
                tokio::time::sleep(HEARTBEAT).await;
                let req = HeartbeatRequest {
                    actor_id,
                    env_steps: steps.load(Ordering::SeqCst),
                    version: 0,
                };
                match client.heartbeat(req).await {
                    Ok(r) if r.get_ref().finished => {
                        f.store(true, Ordering::SeqCst);
                        return;
                    }
                    Ok(_) => {}
                    Err(s) => {
                        *e.lock().expect("heartbeat lock") =
                            Some(format!("heartbeat: {} ({:?})", s.message(), s.code()));
                        return;
                    }
                }
            }
        });
        Self {
            finished,
            failure,
            env_steps,
            task,
        }
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.task.abort();
    }
}
