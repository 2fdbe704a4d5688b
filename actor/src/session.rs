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
use crate::acting::Acting;
use crate::failure::{classify, fatal, retry, Failure};
use crate::heartbeat::Heartbeat;
use crate::kept::Kept;
use crate::link::Link;
use crate::registration::{open_shm, register};
use crate::run_setup::RunSetup;
use crate::trust::PythonTrust;
use crate::Cli;
use anyhow::{anyhow, Context, Result};
use soap_common::acting::Lanes;
use soap_proto::client::{connect, unary, Client};
use soap_proto::shm::ShmActor;
use soap_proto::{HeartbeatRequest, RegisterReply, RunInfoRequest, Transport};
use std::time::{Duration, Instant};
use tokio::runtime::Runtime;

/// Largest weights message accepted (a Humanoid network is a few MB).
const MAX_WEIGHTS_BYTES: usize = 256 << 20;
/// First and largest pause between reconnection attempts.
const BACKOFF: (Duration, Duration) = (Duration::from_millis(100), Duration::from_secs(5));
/// How long an actor that stops for good waits to tell the learner why.
const LEAVING_TIMEOUT: Duration = Duration::from_secs(5);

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
        lanes: usize::from(cli.acting_lanes),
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

/// Where the learner is, how to talk to it and how to act for it.
struct Target<'a> {
    url: &'a str,
    token: Option<&'a str>,
    tls_ca: Option<&'a [u8]>,
    /// Which of the learner's Python this actor runs.
    trust: PythonTrust,
    /// The lanes each chunk is collected in (`--acting-lanes`).
    lanes: usize,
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
        lanes: Lanes::new(target.lanes),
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
    soap_envs::gym::watchdog::set_hang_hook(Box::new(move |reason| {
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
        std::process::exit(soap_envs::gym::watchdog::HUNG_EXIT);
    }));
}
