//! The `soap.v1.Learner` gRPC service: the control plane for every actor and the data plane
//! for actors that are not on the learner's host (ARCHITECTURE.md, "Overview", "Distribution", "Reliability and
//! security").
//!
//! The control-plane calls are handled here; the two data-plane streams are handled by
//! [`super::chunks_in`] (trajectories in) and [`super::weights_out`] (weights out). Candle never
//! runs on these tokio workers.
use super::registry::{clean_label, IdentityError, RegisterError, MAX_LABEL_CHARS};
use super::{chunks_in, weights_out, Shared};
use soap_proto::learner_server::Learner;
use soap_proto::{
    EnvSlice, HeartbeatReply, HeartbeatRequest, Losses, RegisterReply, RegisterRequest, RunInfo, RunInfoRequest,
    StatusReply, StatusRequest, StreamSummary, TrajectoryChunk, Transport, WeightsRequest,
};
use std::sync::atomic::Ordering;
use std::sync::Arc;
use tonic::{Request, Response, Status, Streaming};

/// Most envs one actor may ask for (a typo guard; sync runs are bounded by their slots anyway).
pub(super) const MAX_ACTOR_ENVS: u32 = 4096;

/// The service over the run's shared state. The token is checked in front of it
/// ([`super::server`]), before a request body is read.
#[derive(Clone)]
pub struct LearnerService {
    shared: Arc<Shared>,
}

impl LearnerService {
    /// Serves `shared`.
    pub fn new(shared: Arc<Shared>) -> Self {
        Self { shared }
    }
}

/// A registration refusal as a gRPC status the actor can act on: RESOURCE_EXHAUSTED is worth
/// retrying (slots may free up, the rate limit refills), OUT_OF_RANGE is not.
fn register_status(e: RegisterError) -> Status {
    match e {
        RegisterError::TooMany { .. } => Status::out_of_range(e.to_string()),
        RegisterError::NoSlots { .. } | RegisterError::Full | RegisterError::RateLimited => {
            Status::resource_exhausted(e.to_string())
        }
    }
}

#[tonic::async_trait]
impl Learner for LearnerService {
    async fn get_run_info(&self, _request: Request<RunInfoRequest>) -> Result<Response<RunInfo>, Status> {
        let finished = self.shared.finished.load(Ordering::SeqCst);
        Ok(Response::new(RunInfo {
            finished,
            ..self.shared.info.clone()
        }))
    }

    async fn register(&self, request: Request<RegisterRequest>) -> Result<Response<RegisterReply>, Status> {
        let req = request.into_inner();
        let shared = &self.shared;
        let (Some(name), Some(host)) = (clean_label(&req.name), clean_label(&req.host)) else {
            return Err(Status::invalid_argument(format!(
                "name and host must have at most {MAX_LABEL_CHARS} characters"
            )));
        };
        if req.env_id != shared.config.env {
            return Err(Status::invalid_argument(format!(
                "this run trains {}, not {}",
                shared.config.env, req.env_id
            )));
        }
        if req.n_envs > MAX_ACTOR_ENVS {
            return Err(Status::invalid_argument(format!(
                "n_envs {} is not in 0..={MAX_ACTOR_ENVS} (0: what the run offers)",
                req.n_envs
            )));
        }
        let transport = match Transport::try_from(req.transport) {
            Ok(Transport::Grpc) => Transport::Grpc,
            Ok(Transport::Shm) if shared.info.shm_prefix.is_empty() => {
                return Err(Status::failed_precondition(
                    "shared memory is disabled on this learner: use --transport grpc",
                ));
            }
            Ok(Transport::Shm) => Transport::Shm,
            _ => {
                return Err(Status::invalid_argument(
                    "transport must be grpc or shm (an actor resolves auto itself)",
                ))
            }
        };
        if shared.finished.load(Ordering::SeqCst) {
            return Err(Status::failed_precondition(soap_proto::TRAINING_OVER));
        }
        let granted = shared
            .registry
            .lock()
            .expect("registry lock")
            .register(name, host, transport, req.n_envs as usize)
            .map_err(register_status)?;
        Ok(Response::new(RegisterReply {
            actor_id: granted.id,
            first_env: granted.first_env as u32,
            n_envs: granted.n_envs as u32,
            chunk_steps: shared.info.chunk_steps,
            sync: shared.info.sync,
            config: Some(shared.config_wire.clone()),
            run_id: shared.info.run_id.clone(),
            secret: granted.secret.to_vec().into(),
        }))
    }

    async fn stream_trajectories(
        &self,
        request: Request<Streaming<TrajectoryChunk>>,
    ) -> Result<Response<StreamSummary>, Status> {
        chunks_in::receive(&self.shared, request.into_inner())
            .await
            .map(Response::new)
    }

    type SubscribeWeightsStream = weights_out::WeightsStream;

    async fn subscribe_weights(
        &self,
        _request: Request<WeightsRequest>,
    ) -> Result<Response<Self::SubscribeWeightsStream>, Status> {
        Ok(Response::new(weights_out::subscribe(&self.shared)))
    }

    async fn heartbeat(&self, request: Request<HeartbeatRequest>) -> Result<Response<HeartbeatReply>, Status> {
        let req = request.into_inner();
        if !req.leaving.is_empty() {
            let mut registry = self.shared.registry.lock().expect("registry lock");
            return match registry.leave(req.actor_id, &req.secret, &req.leaving) {
                Ok(()) => {
                    tracing::warn!("actor {} left: {}", req.actor_id, req.leaving);
                    Ok(Response::new(HeartbeatReply {
                        finished: self.shared.finished.load(Ordering::SeqCst),
                        version: self.shared.version.load(Ordering::SeqCst),
                        slices: Vec::new(),
                        accepted_chunks: 0,
                    }))
                }
                Err(e @ IdentityError::Forged(_)) => Err(Status::unauthenticated(e.to_string())),
                Err(e) => Err(Status::not_found(e.to_string())),
            };
        }
        let (held, accepted_chunks) = {
            let mut registry = self.shared.registry.lock().expect("registry lock");
            let held = registry.heartbeat(req.actor_id, &req.secret);
            let accepted = registry.get_mut(req.actor_id).map_or(0, |a| a.tally.chunks.get());
            (held, accepted)
        };
        let slices = match held {
            Ok(slices) => slices,
            Err(e @ IdentityError::Forged(_)) => return Err(Status::unauthenticated(e.to_string())),
            Err(e) => return Err(Status::not_found(e.to_string())),
        };
        Ok(Response::new(HeartbeatReply {
            finished: self.shared.finished.load(Ordering::SeqCst),
            version: self.shared.version.load(Ordering::SeqCst),
            slices: if self.shared.info.sync {
                slices.into_iter().map(EnvSlice::from).collect()
            } else {
                Vec::new()
            },
            accepted_chunks,
        }))
    }

    async fn status(&self, _request: Request<StatusRequest>) -> Result<Response<StatusReply>, Status> {
        let shared = &self.shared;
        let p = shared.progress.lock().expect("progress lock").clone();
        let actors = shared.registry.lock().expect("registry lock").rows();
        let c = &shared.counters;
        Ok(Response::new(StatusReply {
            run_id: shared.info.run_id.clone(),
            algo: shared.config.algo.to_string(),
            env: shared.config.env.clone(),
            version: shared.version.load(Ordering::SeqCst),
            env_steps: p.row.env_steps,
            total_steps: shared.config.total_steps,
            updates: p.row.updates,
            sps: p.row.sps,
            ep_return_mean: finite(p.row.ep_return_mean),
            ep_len_mean: finite(p.row.ep_len_mean),
            episodes: p.row.episodes,
            losses: Some(Losses {
                policy_loss: p.row.losses.policy_loss,
                value_loss: p.row.losses.value_loss,
                entropy: p.row.losses.entropy,
                approx_kl: p.row.losses.approx_kl,
                clipfrac: p.row.losses.clipfrac,
                explained_variance: finite(p.row.explained_variance),
            }),
            queue_depth: (shared.queue_capacity - shared.chunks.capacity()) as u64,
            actors,
            mode: if shared.info.sync { "sync" } else { "async" }.to_string(),
            rejected_chunks: c.rejected_chunks.get(),
            stale_chunks: c.stale_chunks.get(),
            lost_actors: c.lost_actors.get(),
            checkpoints: p.checkpoints,
            skipped_minibatches: p.skipped_minibatches,
            finished: shared.finished.load(Ordering::SeqCst),
            mean_policy_lag: c.lag_sum.get() as f64 / c.accepted_chunks.get().max(1) as f64,
            unauthenticated_calls: c.unauthenticated.get(),
        }))
    }
}

/// A figure that is undefined (no episode yet, no variance) is left unset rather than sent as NaN.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}
