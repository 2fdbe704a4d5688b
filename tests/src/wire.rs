//! The actor protocol from the test's side: well-formed corridor chunks and registrations, one
//! chunk sent on its own stream, the learner's refusal counters, and a tokio runtime to drive
//! them. Shared so every black-box test that forges or probes chunks starts from the same valid
//! message and changes only the field under test.
use prost::bytes::Bytes;
use soap_proto::client::Client;
use soap_proto::{RegisterRequest, StatusRequest, TrajectoryChunk, Transport};

/// Options n in these runs: the default `options.n_options`, which no wire test overrides.
const CORRIDOR_OPTIONS: usize = 4;

/// A well-formed corridor chunk (Discrete(5) one-hot obs, n = 4 options, uniform ζ and Ψ) from
/// actor `id` with its `secret`, sequence number `seq` and `n_steps` steps of one env.
pub fn corridor_chunk(id: u64, secret: &Bytes, seq: u64, n_steps: usize) -> TrajectoryChunk {
    let n = CORRIDOR_OPTIONS;
    TrajectoryChunk {
        actor_id: id,
        seq,
        version: 0,
        first_env: 0,
        n_envs: 1,
        n_steps: n_steps as u32,
        obs: vec![1.0; n_steps],
        actions: vec![0.0; n_steps],
        reward: vec![0.0; n_steps],
        terminated: vec![0; n_steps].into(),
        truncated: vec![0; n_steps].into(),
        zeta: vec![0.25; n_steps * n],
        log_pi: vec![-0.69; n_steps * n],
        psi: vec![0.25; n_steps * n * n],
        value: vec![0.0; n_steps * n],
        value_next: vec![0.0; n_steps * n],
        secret: secret.clone(),
        ..Default::default()
    }
}

/// A registration of one corridor-l3 env named `name` over `transport`.
pub fn registration(name: &str, transport: Transport) -> RegisterRequest {
    RegisterRequest {
        name: name.into(),
        host: "test".into(),
        env_id: "corridor-l3".into(),
        n_envs: 1,
        transport: transport as i32,
    }
}

/// Registers `name` over `transport` (see [`registration`]); the granted actor id and secret.
pub async fn register(client: &mut Client, name: &str, transport: Transport) -> (u64, Bytes) {
    let granted = client
        .register(registration(name, transport))
        .await
        .expect("registration granted")
        .into_inner();
    (granted.actor_id, granted.secret)
}

/// Sends one chunk on a fresh trajectory stream; the call's status on refusal.
pub async fn send_chunk(client: &mut Client, chunk: TrajectoryChunk) -> Result<(), tonic::Status> {
    client
        .stream_trajectories(tokio_stream::iter(vec![chunk]))
        .await
        .map(|_| ())
}

/// The learner's `(rejected_chunks, unauthenticated_calls, version)` from Status.
pub async fn counters(client: &mut Client) -> (u64, u64, u64) {
    let s = client.status(StatusRequest {}).await.expect("status").into_inner();
    (s.rejected_chunks, s.unauthenticated_calls, s.version)
}

/// A single-threaded tokio runtime for a test's client calls.
pub fn current_thread_rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("tokio runtime")
}

/// A token random per run (pid and clock), so nothing in the repository could match it.
pub fn random_token(prefix: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!("{prefix}-{:x}-{:x}", std::process::id(), nanos)
}
