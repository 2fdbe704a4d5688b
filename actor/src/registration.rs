//! Joining a run: the transport ([`open_shm`]) and the registration ([`register`]).
use crate::failure::{classify, fatal, Failure};
use crate::{Cli, TransportArg};
use anyhow::anyhow;
use soap_proto::client::{unary, Client};
use soap_proto::shm::{ShmActor, ShmConfig};
use soap_proto::{RegisterReply, RegisterRequest, RunInfo, Transport};
use std::time::Duration;
use tokio::runtime::Runtime;

/// Longest wait for room in the learner's shared-memory queue.
const SHM_SEND_TIMEOUT: Duration = Duration::from_secs(10);

/// The transport the flags and the learner allow: shared memory when asked for (or, with
/// `auto`, when the learner's services are visible from here), else gRPC.
pub(crate) fn open_shm(cli: &Cli, info: &RunInfo) -> Result<Option<ShmActor>, Failure> {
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
pub(crate) fn register(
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

/// The shm config the learner derived from the same run info.
fn shm_config(info: &RunInfo) -> ShmConfig {
    let mut cfg = ShmConfig::for_run(info.run_id.clone(), info.max_chunk_bytes as usize);
    // Long enough for a learner busy with an update, short enough that a dead learner is
    // noticed and the actor goes back to reconnecting.
    cfg.send_timeout = SHM_SEND_TIMEOUT;
    cfg
}

/// This host's name, as the learner's `Status` shows it.
fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
