//! [`Heartbeat`]: the control plane of one session, a task that keeps the actor registered
//! and learns the learner's news for the acting loop.
use soap_proto::client::{unary, Client};
use soap_proto::HeartbeatRequest;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::runtime::Runtime;
use tokio_util::sync::CancellationToken;

/// Heartbeat period; the learner's actor timeout is several of these.
const HEARTBEAT: Duration = Duration::from_secs(1);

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
pub(crate) struct Heartbeat {
    state: Arc<Mutex<BeatState>>,
    stop: CancellationToken,
}

impl Heartbeat {
    /// Starts the heartbeat task of registered actor `actor_id` on `rt`.
    pub(crate) fn start(rt: &Runtime, mut client: Client, actor_id: u64, secret: Vec<u8>) -> Self {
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

    /// The learner said training is over.
    pub(crate) fn is_finished(&self) -> bool {
        self.state.lock().expect("heartbeat lock").finished
    }

    /// Why the heartbeat stopped, once.
    pub(crate) fn failure(&self) -> Option<String> {
        self.state.lock().expect("heartbeat lock").failure.take()
    }

    /// Chunks the learner accepted from this actor, as its last reply said.
    pub(crate) fn accepted(&self) -> u64 {
        self.state.lock().expect("heartbeat lock").accepted
    }

    /// The slices held now, once after each change.
    pub(crate) fn take_slices(&self) -> Option<Vec<(usize, usize)>> {
        self.state.lock().expect("heartbeat lock").slices.take()
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.stop.cancel();
    }
}
