//! The memory that decoded chunks waiting for the trainer's queue may hold, across every
//! stream of every actor. A chunk is decoded (frame stacks expanded about 16×) before it waits
//! for room in the bounded queue, so without a bound each open stream could hold one more
//! decoded chunk. Each stream takes its chunk's decoded size from this budget before decoding
//! and gives it back once the chunk is in the queue (whose own size is bounded by its
//! capacity): a stream that finds the budget spent waits, which backpressures its sender.
use soap_proto::chunk::ChunkSpec;
use soap_proto::TrajectoryChunk;
use std::sync::Arc;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};

/// Bytes the waiting decoded chunks may hold together.
pub const MAX_WAITING_DECODED_BYTES: usize = 1 << 30;

/// The budget, counted in KiB.
#[derive(Clone, Debug)]
pub struct DecodedBudget {
    kib: Arc<Semaphore>,
    total_kib: u32,
}

impl DecodedBudget {
    /// A budget of `bytes`.
    pub fn new(bytes: usize) -> Self {
        let total_kib = u32::try_from(bytes.div_ceil(1024)).unwrap_or(u32::MAX).max(1);
        Self {
            kib: Arc::new(Semaphore::new(total_kib as usize)),
            total_kib,
        }
    }

    /// Waits until `chunk`'s decoded size (bounded by the budget: one chunk always fits) is
    /// free, and holds it until the permit drops; `None` once the budget is closed.
    pub async fn reserve(
        &self,
        spec: &ChunkSpec,
        chunk: &TrajectoryChunk,
        max_envs: u32,
    ) -> Option<OwnedSemaphorePermit> {
        let kib = decoded_kib(spec, chunk.n_envs.min(max_envs)).min(self.total_kib);
        Arc::clone(&self.kib).acquire_many_owned(kib).await.ok()
    }

    /// KiB free now.
    pub fn available_kib(&self) -> usize {
        self.kib.available_permits()
    }
}

/// An upper bound on the decoded size of a chunk of `n_envs` envs of this run, in KiB: every
/// per-step field of the rollout (observation, action, ζ, log π, Ψ, values, reward, done, raw
/// reward) as f32s, plus the recurrent state.
pub fn decoded_kib(spec: &ChunkSpec, n_envs: u32) -> u32 {
    let n = spec.n_options;
    let per_step = spec.obs_dim + spec.act_dim + n * (4 + n) + 4;
    let floats = (n_envs as usize)
        .saturating_mul(spec.chunk_steps)
        .saturating_mul(per_step)
        .saturating_add((n_envs as usize).saturating_mul(spec.state_dim));
    u32::try_from(floats.saturating_mul(4).div_ceil(1024))
        .unwrap_or(u32::MAX)
        .max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(obs_dim: usize) -> ChunkSpec {
        ChunkSpec {
            n_options: 4,
            obs_dim,
            act_dim: 1,
            n_actions: Some(4),
            chunk_steps: 128,
            normalize: false,
            state_dim: 0,
            state_one_hot: false,
            frame_stack: 4,
            games: true,
        }
    }

    /// Streams that would together hold more than the budget wait for one another; a chunk
    /// larger than the whole budget still gets through alone (no deadlock).
    #[test]
    fn waiting_decoded_chunks_stay_within_the_budget() {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async {
            let atari = spec(4 * 84 * 84);
            let chunk = TrajectoryChunk {
                n_envs: 8,
                ..Default::default()
            };
            let one = decoded_kib(&atari, 8);
            // 8 envs x 128 steps x 28k floats: about 113 MiB decoded.
            assert!(one > 100 << 10 && one < 130 << 10, "{one} KiB");
            let budget = DecodedBudget::new(3 * one as usize * 1024);
            let held: Vec<_> = futures_three(&budget, &atari, &chunk).await;
            assert_eq!(held.len(), 3);
            assert_eq!(budget.available_kib(), 0);
            let fourth = tokio::time::timeout(
                std::time::Duration::from_millis(100),
                budget.reserve(&atari, &chunk, 4096),
            );
            assert!(fourth.await.is_err(), "a fourth waits while three are held");
            drop(held);
            assert!(budget.reserve(&atari, &chunk, 4096).await.is_some());
            let tiny = DecodedBudget::new(1024);
            assert!(
                tiny.reserve(&atari, &chunk, 4096).await.is_some(),
                "one chunk always fits"
            );
            // A claimed env count beyond the actor limit is charged at the limit.
            let lying = TrajectoryChunk {
                n_envs: u32::MAX,
                ..Default::default()
            };
            assert_eq!(decoded_kib(&atari, lying.n_envs.min(4096)), decoded_kib(&atari, 4096));
        });
    }

    async fn futures_three(
        budget: &DecodedBudget,
        spec: &ChunkSpec,
        chunk: &TrajectoryChunk,
    ) -> Vec<OwnedSemaphorePermit> {
        let mut out = Vec::new();
        for _ in 0..3 {
            out.push(budget.reserve(spec, chunk, 4096).await.unwrap());
        }
        out
    }
}
