//! A connected actor's life: find the run, choose the transport, register, then act in a loop
//! of (newest weights → collect one chunk per env slice → send), until the learner says
//! training is over. When the learner goes away the session ends with a retryable error and
//! [`run`] reconnects with backoff, keeping the environments (and their ζ) of every slice it
//! gets back.
//!
//! In a synchronous run the learner may hand this actor the slices of a lost actor (and take
//! them back for a newcomer); the heartbeat reply lists the slices held now, and the actor
//! steps one [`Collector`] per slice, fresh ones seeded from the run seed and the global env
//! index, so no env slot of the run waits for a replacement that nobody starts.
use crate::link::Link;
use crate::trust::PythonTrust;
use crate::{Cli, TransportArg};
use anyhow::{anyhow, Context, Result};
use soap_common::acting::Collector;
use soap_common::config::TrainConfig;
use soap_common::env::{make_env, Environment};
use soap_common::model::{InferenceNet, PolicySpec};
use soap_common::normalize::NormStats;
use soap_common::trajectory::Rollout;
use soap_common::transport::{ShmActor, ShmConfig};
use soap_proto::client::{connect, unary, Client};
use soap_proto::{
    HeartbeatRequest, RegisterReply, RegisterRequest, RunInfo, RunInfoRequest, TrajectoryChunk, Transport, Weights,
};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::runtime::Runtime;
use tokio_util::sync::CancellationToken;

/// Largest weights message accepted (a Humanoid network is a few MB).
const MAX_WEIGHTS_BYTES: usize = 256 << 20;
/// Longest wait for room in the learner's shared-memory queue.
const SHM_SEND_TIMEOUT: Duration = Duration::from_secs(10);
/// Heartbeat period; the learner's actor timeout is several of these.
const HEARTBEAT: Duration = Duration::from_secs(1);
/// First and largest pause between reconnection attempts.
const BACKOFF: (Duration, Duration) = (Duration::from_millis(100), Duration::from_secs(5));
/// How long an actor that stops for good waits to tell the learner why.
const LEAVING_TIMEOUT: Duration = Duration::from_secs(5);

/// Why a session ended before the learner finished training (`Ok(())` means it did).
enum Failure {
    /// Retrying cannot help (wrong token, wrong env, more envs than the run has).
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

fn fatal(error: impl Into<anyhow::Error>) -> Failure {
    Failure::Fatal(error.into())
}

/// A gRPC refusal: authentication, argument and range errors are final (the learner said
/// retrying the same request cannot succeed), the rest are retried.
fn classify(context: &str, s: tonic::Status) -> Failure {
    use tonic::Code;
    let error = anyhow!("{context}: {} ({:?})", s.message(), s.code());
    match s.code() {
        Code::Unauthenticated | Code::InvalidArgument | Code::PermissionDenied | Code::OutOfRange => {
            Failure::Fatal(error)
        }
        _ => retry(error),
    }
}

/// Acts for the learner at `url` until training is over; reconnects with backoff and gives up
/// after `give_up` without progress.
pub fn run(url: &str, cli: &Cli, token: Option<&str>, give_up: Duration) -> Result<()> {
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
    let target = Target {
        url,
        token,
        tls_ca: tls_ca.as_deref(),
        trust: PythonTrust::new(url, tls_ca.is_some(), &cli.allow_learner_python, !cli.distrust_loopback),
    };
    let mut kept = Kept::default();
    let mut backoff = BACKOFF.0;
    let mut last_progress = Instant::now();
    loop {
        match session(&rt, &target, cli, &mut kept) {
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
                tracing::warn!("{error:#}; reconnecting in {backoff:?}");
                std::thread::sleep(backoff);
                backoff = (backoff * 2).min(BACKOFF.1);
            }
        }
    }
}

/// Where the learner is and how to talk to it.
struct Target<'a> {
    url: &'a str,
    token: Option<&'a str>,
    tls_ca: Option<&'a [u8]>,
    /// Which of the learner's Python this actor runs.
    trust: PythonTrust,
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

/// One connection to the learner, from run info to "training is over" or a failure.
fn session(rt: &Runtime, target: &Target, cli: &Cli, kept: &mut Kept) -> Result<(), Failure> {
    let mut client: Client = rt
        .block_on(connect(target.url, target.token, target.tls_ca, MAX_WEIGHTS_BYTES))
        .map_err(retry)?;
    let info = rt
        .block_on(client.get_run_info(unary(RunInfoRequest {})))
        .map_err(|s| classify("run info", s))?
        .into_inner();
    if info.finished {
        // The learner ended the run while we were away (or it closed our streams to finish).
        return Ok(());
    }
    let shm = open_shm(cli, &info)?;
    let transport = if shm.is_some() { Transport::Shm } else { Transport::Grpc };
    let Some(reply) = register(rt, &mut client, cli, &info, transport)? else {
        // The run ended between the run info and the registration.
        return Ok(());
    };
    let outcome = registered(rt, target, kept, &client, shm, &reply, info.total_envs);
    if let Err(Failure::Fatal(e)) = &outcome {
        // Stopping for good (an env raised, the run needs Python this actor refuses, ...): say
        // why, so the learner frees the slots now and Status shows the reason; best effort, the
        // exit code says it too.
        let req = HeartbeatRequest {
            actor_id: reply.actor_id,
            secret: reply.secret.clone(),
            leaving: format!("{e:#}").replace('\n', " "),
        };
        let said = rt.block_on(async { tokio::time::timeout(LEAVING_TIMEOUT, client.heartbeat(unary(req))).await });
        if !matches!(said, Ok(Ok(_))) {
            tracing::warn!("could not tell the learner why this actor stops");
        }
    }
    outcome
}

/// A registered actor's session: set up the run (the envs of `reply`'s slice out of
/// `total_envs`), then act until it ends.
fn registered(
    rt: &Runtime,
    target: &Target,
    kept: &mut Kept,
    client: &Client,
    shm: Option<ShmActor>,
    reply: &RegisterReply,
    total_envs: u32,
) -> Result<(), Failure> {
    let run = RunSetup::new(reply, &target.trust)?;
    kept.join(&reply.run_id);
    leave_if_an_env_hangs(rt, client, reply);
    tracing::info!(
        "registered as {} for envs {}..{} of {} over {}",
        reply.actor_id,
        reply.first_env,
        reply.first_env + reply.n_envs,
        reply.run_id,
        if shm.is_some() { "shm" } else { "grpc" }
    );
    let own = vec![(reply.first_env as usize, reply.n_envs as usize)];
    crate::grant::check(&own, run.chunk_steps, run.obs_dim).map_err(|e| fatal(anyhow!(e)))?;
    let mut envs = kept.reconcile(&own, &run).map_err(fatal)?;
    let mut link = match shm {
        Some(s) => Link::shm(s),
        None => Link::grpc(rt, client, reply.actor_id),
    };
    let beat = Heartbeat::start(rt, client.clone(), reply.actor_id, reply.secret.to_vec());
    let mut acting = Acting {
        actor_id: reply.actor_id,
        secret: reply.secret.clone(),
        sync: reply.sync,
        // Until the learner says otherwise: enough for this actor alone to fill an update.
        per_version: (total_envs as usize).div_ceil(reply.n_envs.max(1) as usize).max(1),
        policy: None,
        seq: 0,
    };
    let outcome = acting.act(rt, &run, &mut link, &beat, kept, &mut envs);
    kept.park(envs);
    outcome
}

/// Installs the gym watchdog's hang hook: a hung env's call cannot be interrupted, so the
/// watchdog thread tells the learner why this actor leaves (its slots are freed at once and
/// `Status` shows the reason), logs it and exits with the watchdog's code.
fn leave_if_an_env_hangs(rt: &Runtime, client: &Client, reply: &RegisterReply) {
    let (handle, client, actor_id, secret) = (
        rt.handle().clone(),
        client.clone(),
        reply.actor_id,
        reply.secret.clone(),
    );
    soap_common::env::gym::watchdog::set_hang_hook(Box::new(move |reason| {
        tracing::error!("{reason}");
        let req = HeartbeatRequest {
            actor_id,
            secret: secret.clone(),
            leaving: reason.to_string(),
        };
        let mut client = client.clone();
        let said = handle.block_on(async { tokio::time::timeout(LEAVING_TIMEOUT, client.heartbeat(unary(req))).await });
        if !matches!(said, Ok(Ok(_))) {
            tracing::warn!("could not tell the learner why this actor stops");
        }
        std::process::exit(soap_common::env::gym::watchdog::HUNG_EXIT);
    }));
}

/// The transport the flags and the learner allow: shared memory when asked for (or, with
/// `auto`, when the learner's services are visible from here), else gRPC.
fn open_shm(cli: &Cli, info: &RunInfo) -> Result<Option<ShmActor>, Failure> {
    match cli.transport {
        TransportArg::Grpc => Ok(None),
        _ if info.shm_prefix.is_empty() => {
            if cli.transport == TransportArg::Shm {
                return Err(fatal(anyhow!(
                    "--transport shm: the learner serves no shared memory (started with --no-shm)"
                )));
            }
            Ok(None)
        }
        TransportArg::Shm => Ok(Some(
            ShmActor::open(&shm_config(info)).map_err(|e| fatal(anyhow!("--transport shm: {e}")))?,
        )),
        TransportArg::Auto => Ok(ShmActor::open(&shm_config(info)).ok()),
    }
}

/// Joins the run; without `--envs` it asks for what the run offers (0).
fn register(
    rt: &Runtime,
    client: &mut Client,
    cli: &Cli,
    info: &RunInfo,
    transport: Transport,
) -> Result<Option<RegisterReply>, Failure> {
    let env = info
        .env
        .as_ref()
        .ok_or_else(|| fatal(anyhow!("the learner sent no env spec")))?;
    let name = cli
        .name
        .clone()
        .unwrap_or_else(|| format!("{}-{}", hostname(), std::process::id()));
    let request = RegisterRequest {
        name,
        host: hostname(),
        env_id: env.env_id.clone(),
        n_envs: cli.envs.unwrap_or(0) as u32,
        transport: transport as i32,
    };
    let reply = match rt.block_on(client.register(unary(request))) {
        Ok(reply) => reply.into_inner(),
        Err(s) if is_training_over(&s) => return Ok(None),
        Err(s) => return Err(classify("register", s)),
    };
    if reply.n_envs == 0 {
        return Err(fatal(anyhow!("the learner granted no envs")));
    }
    Ok(Some(reply))
}

/// Whether `Register` was refused because the run is over (`None` from [`register`]).
fn is_training_over(s: &tonic::Status) -> bool {
    s.code() == tonic::Code::FailedPrecondition && s.message() == soap_proto::TRAINING_OVER
}

/// What the run's config fixes for every slice: env, network shape, normalisation.
struct RunSetup {
    config: TrainConfig,
    spec: PolicySpec,
    obs_dim: usize,
    chunk_steps: usize,
}

impl RunSetup {
    fn new(reply: &RegisterReply, trust: &PythonTrust) -> Result<Self, Failure> {
        let wire = reply
            .config
            .clone()
            .ok_or_else(|| fatal(anyhow!("the learner sent no config")))?;
        let config = TrainConfig::try_from(wire).map_err(|e| fatal(anyhow!("the learner's config: {e}")))?;
        // Nothing the config names is imported before this actor agreed to run it.
        trust.check(&config).map_err(fatal)?;
        // The run's `gym:` imports and kwargs, for every env this actor builds.
        soap_common::env::gym::configure(&config.gym);
        let probe = make_env(&config.env).map_err(fatal)?;
        let spec = config.policy_spec(probe.observation_space(), probe.action_space(), probe.image_shape());
        Ok(Self {
            obs_dim: probe.observation_space().raw_dim(),
            spec,
            config,
            chunk_steps: reply.chunk_steps as usize,
        })
    }
}

/// The envs of one slice of the run and what this actor sent for them.
struct SliceEnvs {
    first_env: usize,
    n_envs: usize,
    collector: Collector,
    rollout: Rollout,
    /// What the last normaliser report covered: the next report is the data seen since.
    reported: Option<NormStats>,
    /// Version of the last chunk sent for this slice.
    last_sent: Option<u64>,
    /// Chunks sent on `last_sent` (async budget).
    sent_on_version: usize,
    /// Whether a chunk of frame stacks went as f32s (said once: it is 4k times bigger).
    warned_unframed: bool,
}

impl SliceEnvs {
    /// Fresh envs `first_env..first_env + n_envs`, seeded from the run seed and their global
    /// indices (as an in-process run seeds them).
    fn new(first_env: usize, n_envs: usize, run: &RunSetup) -> Result<Self> {
        let config = &run.config;
        let mut collector = Collector::slice(&config.env, first_env, n_envs, run.spec.n_options, config.seed)?;
        if config.ppo.normalize {
            collector = collector.normalized(config.ppo.gamma);
        }
        let reported = collector.normalizer().map(|_| NormStats::new(run.obs_dim));
        Ok(Self {
            first_env,
            n_envs,
            rollout: Rollout::new(collector.shape(run.chunk_steps)),
            collector,
            reported,
            last_sent: None,
            sent_on_version: 0,
            warned_unframed: false,
        })
    }

    /// Whether to collect a chunk for this slice with weights `version` now. Sync: one chunk
    /// per slice per version. Async: at most `per_version` chunks on one version (the
    /// learner's budget: the connected actors together fill about one update); more would
    /// only go stale.
    fn ready(&self, version: u64, sync: bool, per_version: usize) -> bool {
        match self.last_sent {
            None => true,
            Some(sent) if sync => version > sent,
            Some(sent) => version > sent || self.sent_on_version < per_version,
        }
    }

    /// Notes a chunk sent on `version`.
    fn sent(&mut self, version: u64) {
        self.sent_on_version = if self.last_sent == Some(version) {
            self.sent_on_version + 1
        } else {
            1
        };
        self.last_sent = Some(version);
    }

    /// The run's normalisation statistics replace ours; what we saw before is in them.
    fn install_normalizer(&mut self, global: &NormStats) {
        if let Some(norm) = self.collector.normalizer_mut() {
            if self.reported.is_some() && Some(global) != self.reported.as_ref() {
                global.install(norm);
                self.reported = Some(global.clone());
            }
        }
    }

    /// The chunk of the rollout just collected, with the normaliser report of its data.
    /// (Episodes are not reported: the learner sums them from the chunk's raw rewards or game
    /// scores, ending them at its done flags or game ends.)
    fn encode(&mut self, actor_id: u64, seq: u64, secret: prost::bytes::Bytes) -> TrajectoryChunk {
        let mut report = None;
        if let (Some(norm), Some(before)) = (self.collector.normalizer(), self.reported.as_mut()) {
            let now = NormStats::of(norm);
            report = now.since(before);
            *before = now;
        }
        let header = soap_proto::chunk::Header {
            actor_id,
            seq,
            first_env: self.first_env,
        };
        let chunk = soap_proto::chunk::encode(
            &self.rollout,
            header,
            secret,
            self.collector.last_raw_reward(),
            self.collector.last_game_over(),
            report.as_ref(),
        );
        if self.rollout.shape.frame_len().is_some() && chunk.frames.is_empty() && !self.warned_unframed {
            self.warned_unframed = true;
            tracing::warn!(
                "envs {}..: observations are not stacks of byte frames (normalised?), so chunks carry \
                 f32 stacks ({} bytes; the learner refuses chunks above --max-chunk-mib)",
                self.first_env,
                prost::Message::encoded_len(&chunk)
            );
        }
        chunk
    }
}

/// Environments an actor keeps across reconnections to the same run, by slice.
#[derive(Default)]
struct Kept {
    run_id: String,
    slices: Vec<SliceEnvs>,
}

impl Kept {
    /// Forgets envs of another run.
    fn join(&mut self, run_id: &str) {
        if self.run_id != run_id {
            self.run_id = run_id.to_string();
            self.slices.clear();
        }
    }

    /// The envs for exactly `wanted` (first_env, n_envs) slices: kept ones where they match,
    /// fresh ones otherwise; `current` (the slices held so far) goes back to the pool.
    fn reconcile_from(
        &mut self,
        current: Vec<SliceEnvs>,
        wanted: &[(usize, usize)],
        run: &RunSetup,
    ) -> Result<Vec<SliceEnvs>> {
        self.slices.extend(current);
        let mut out = Vec::with_capacity(wanted.len());
        for &(first, n) in wanted {
            match self.slices.iter().position(|s| s.first_env == first && s.n_envs == n) {
                Some(i) => out.push(self.slices.swap_remove(i)),
                None => out.push(SliceEnvs::new(first, n, run)?),
            }
        }
        // Envs of slices handed back are not stepped any more: a later adoption starts afresh.
        self.slices.clear();
        Ok(out)
    }

    /// [`reconcile_from`](Self::reconcile_from) with nothing held yet.
    fn reconcile(&mut self, wanted: &[(usize, usize)], run: &RunSetup) -> Result<Vec<SliceEnvs>> {
        self.reconcile_from(Vec::new(), wanted, run)
    }

    /// Keeps a finished session's envs for the next one. What they sent is forgotten: the
    /// next session may be with a learner restarted from an older checkpoint (in a container
    /// its run id can repeat), whose versions start below the last one sent, and waiting for
    /// it to pass that version would stall both.
    fn park(&mut self, mut envs: Vec<SliceEnvs>) {
        for s in &mut envs {
            s.last_sent = None;
            s.sent_on_version = 0;
        }
        self.slices = envs;
    }
}

/// The acting loop's state within one session.
struct Acting {
    actor_id: u64,
    secret: prost::bytes::Bytes,
    sync: bool,
    per_version: usize,
    policy: Option<(u64, InferenceNet)>,
    seq: u64,
}

impl Acting {
    /// Collects and sends chunks until training is over or the link or heartbeat fails.
    fn act(
        &mut self,
        rt: &Runtime,
        run: &RunSetup,
        link: &mut Link,
        beat: &Heartbeat,
        kept: &mut Kept,
        envs: &mut Vec<SliceEnvs>,
    ) -> Result<(), Failure> {
        loop {
            if let Some(w) = link.latest_weights().map_err(|e| lost(e, beat))? {
                if w.finished {
                    return Ok(());
                }
                self.apply_weights(&w, run, envs)?;
            }
            if beat.is_finished() {
                return Ok(());
            }
            if let Some(e) = beat.failure() {
                return Err(lost(anyhow!(e), beat));
            }
            if let Some(slices) = beat.take_slices().filter(|_| self.sync) {
                crate::grant::check(&slices, run.chunk_steps, run.obs_dim).map_err(|e| fatal(anyhow!(e)))?;
                let current = std::mem::take(envs);
                *envs = kept.reconcile_from(current, &slices, run).map_err(fatal)?;
            }
            let Some((version, net)) = self.policy.as_ref() else {
                link.wait_weights(rt, Duration::from_millis(20));
                continue;
            };
            let version = *version;
            let Some(slice) = envs.iter_mut().find(|s| s.ready(version, self.sync, self.per_version)) else {
                link.wait_weights(rt, Duration::from_millis(20));
                continue;
            };
            slice.rollout.version = version;
            slice.collector.collect(net, &mut slice.rollout).map_err(fatal)?;
            let chunk = slice.encode(self.actor_id, self.seq, self.secret.clone());
            link.send(rt, chunk).map_err(|error| lost(error, beat))?;
            slice.sent(version);
            self.seq += 1;
        }
    }

    /// New weights: the async budget, the run's normalisation statistics, the network.
    fn apply_weights(&mut self, w: &Weights, run: &RunSetup, envs: &mut [SliceEnvs]) -> Result<(), Failure> {
        if w.chunk_budget > 0 {
            self.per_version = w.chunk_budget as usize;
        }
        if let (Some(msg), true) = (&w.normalizer, run.config.ppo.normalize) {
            let global = soap_proto::norm::from_wire(msg.clone())
                .map_err(|e| fatal(anyhow!("normaliser from the learner: {e}")))?;
            for s in envs.iter_mut() {
                s.install_normalizer(&global);
            }
        }
        if self.policy.as_ref().is_none_or(|(v, _)| *v != w.version) {
            let tensors = soap_proto::weights::decode(&w.safetensors).map_err(fatal)?;
            let net = InferenceNet::from_tensors(&run.spec, &tensors)
                .map_err(|e| fatal(anyhow!("weights do not fit the network: {e}")))?;
            self.policy = Some((w.version, net));
        }
        Ok(())
    }
}

/// A failed link: final when the learner refused for good ([`crate::link::Refused`]), else
/// retried, `progressed` when the learner accepted chunks of this session (sent chunks it
/// refused are no progress, so `--give-up-after` still runs).
fn lost(error: anyhow::Error, beat: &Heartbeat) -> Failure {
    if error.downcast_ref::<crate::link::Refused>().is_some() {
        return Failure::Fatal(error);
    }
    Failure::Retry {
        error,
        progressed: beat.accepted() > 0,
    }
}

/// What the heartbeat task learned, for the acting loop.
#[derive(Default)]
struct BeatState {
    finished: bool,
    /// Chunks the learner accepted from this actor, as its last reply said.
    accepted: u64,
    failure: Option<String>,
    /// Slices held now, when they changed since the acting loop last looked.
    slices: Option<Vec<(usize, usize)>>,
    last: Vec<(usize, usize)>,
}

/// The control-plane heartbeat of one session, in a task: keeps the actor registered, learns
/// that training is over, that the learner lost this actor, or (sync) which slices it holds.
struct Heartbeat {
    state: Arc<Mutex<BeatState>>,
    stop: CancellationToken,
}

impl Heartbeat {
    fn start(rt: &Runtime, mut client: Client, actor_id: u64, secret: Vec<u8>) -> Self {
        let state = Arc::new(Mutex::new(BeatState::default()));
        let stop = CancellationToken::new();
        let (shared, token) = (Arc::clone(&state), stop.clone());
        rt.spawn(async move {
            loop {
                tokio::select! {
                    _ = token.cancelled() => return,
                    _ = tokio::time::sleep(HEARTBEAT) => {}
                }
                let req = HeartbeatRequest {
                    actor_id,
                    secret: secret.clone().into(),
                    ..Default::default()
                };
                let reply = client.heartbeat(unary(req)).await;
                let mut s = shared.lock().expect("heartbeat lock");
                match reply {
                    Ok(r) => {
                        let r = r.into_inner();
                        s.accepted = r.accepted_chunks;
                        if r.finished {
                            s.finished = true;
                            return;
                        }
                        let slices: Vec<(usize, usize)> = r
                            .slices
                            .iter()
                            .map(|x| (x.first_env as usize, x.n_envs as usize))
                            .collect();
                        if !slices.is_empty() && slices != s.last {
                            s.last = slices.clone();
                            s.slices = Some(slices);
                        }
                    }
                    Err(e) => {
                        s.failure = Some(format!("heartbeat: {} ({:?})", e.message(), e.code()));
                        return;
                    }
                }
            }
        });
        Self { state, stop }
    }

    fn is_finished(&self) -> bool {
        self.state.lock().expect("heartbeat lock").finished
    }

    fn failure(&self) -> Option<String> {
        self.state.lock().expect("heartbeat lock").failure.take()
    }

    fn accepted(&self) -> u64 {
        self.state.lock().expect("heartbeat lock").accepted
    }

    fn take_slices(&self) -> Option<Vec<(usize, usize)>> {
        self.state.lock().expect("heartbeat lock").slices.take()
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.stop.cancel();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use soap_common::config::ConfigLayers;

    fn corridor_run() -> RunSetup {
        let config = ConfigLayers::new()
            .flag("env", "corridor-l3")
            .flag("algo", "soap")
            .build()
            .unwrap();
        let env = make_env(&config.env).unwrap();
        let spec = config.policy_spec(env.observation_space(), env.action_space(), env.image_shape());
        RunSetup {
            obs_dim: env.observation_space().raw_dim(),
            chunk_steps: 16,
            spec,
            config,
        }
    }

    /// A finished run's refusal of `Register` ends the actor as finished; other refusals of
    /// that code are retried.
    #[test]
    fn a_finished_run_refusing_registration_is_the_end() {
        assert!(is_training_over(&tonic::Status::failed_precondition(
            soap_proto::TRAINING_OVER
        )));
        assert!(!is_training_over(&tonic::Status::failed_precondition(
            "no free slots now"
        )));
        assert!(!is_training_over(&tonic::Status::unavailable(
            soap_proto::TRAINING_OVER
        )));
    }

    /// A learner restarted from its checkpoint publishes versions below the last chunk sent:
    /// envs kept for the next session send on them, sync and async, instead of waiting.
    #[test]
    fn parked_envs_forget_what_they_sent() {
        let run = corridor_run();
        let mut slice = SliceEnvs::new(0, 1, &run).unwrap();
        slice.sent(40);
        slice.sent(40);
        assert!(
            !slice.ready(30, true, 2) && !slice.ready(30, false, 2),
            "within a session"
        );
        let mut kept = Kept::default();
        kept.park(vec![slice]);
        let back = kept.reconcile(&[(0, 1)], &run).unwrap();
        assert!(back[0].ready(30, true, 2) && back[0].ready(30, false, 2));
    }
}
