//! The inbound leg of a distributed run: admitted chunks from the queue, offered to the sync or
//! async batch, and each whole batch handed to the training loop as one rollout.
use super::Actors;
use crate::serve::assemble::Offer;
use crate::serve::Inbound;
use crate::source::Collected;
use anyhow::Result;
use std::time::{Duration, Instant};

/// How often the wait for chunks wakes to expire silent actors and re-announce the budget.
const TICK: Duration = Duration::from_millis(100);

impl Actors {
    /// The next rollout of the run's env count: waits for chunks, offering each admitted one
    /// to the batch of this mode, until a batch is whole or the run shuts down.
    pub(super) fn take_rollout(&mut self) -> Result<Option<Collected<'_>>> {
        loop {
            let taken = if self.opts.sync {
                self.sync_batch.take()
            } else {
                let stale = self.async_batch.drop_stale(self.version) as u64;
                if stale > 0 {
                    self.shared.counters.stale_chunks.add(stale);
                }
                self.async_batch.take()
            };
            if let Some(rollout) = taken {
                self.ready = Some((rollout, std::mem::take(&mut self.pending)));
                let (rollout, episodes) = self.ready.as_ref().expect("just set");
                return Ok(Some(Collected { rollout, episodes }));
            }
            if self.shutdown.is_cancelled() {
                return Ok(None);
            }
            self.housekeeping();
            let Some(rx) = self.chunks.as_mut() else {
                return Ok(None);
            };
            let shutdown = self.shutdown.clone();
            let inbound = self.runtime.block_on(async {
                tokio::select! {
                    _ = shutdown.cancelled() => None,
                    r = tokio::time::timeout(TICK, rx.recv()) => r.ok().flatten(),
                }
            });
            if let Some(inbound) = inbound {
                self.offer(inbound);
            }
        }
    }

    /// Expires silent actors, re-announces a changed async budget, notes exited local actors.
    fn housekeeping(&mut self) {
        let mut registry = self.shared.registry.lock().expect("registry lock");
        registry.expire(self.opts.actor_timeout);
        // Nobody can be late before the version itself is older than the deadline.
        if self.opts.sync
            && self.published.elapsed() > self.opts.chunk_timeout
            && registry.expire_chunkless(&self.sync_batch.missing(), self.published, self.opts.chunk_timeout) > 0
        {
            // The adopters get the whole deadline for the slots they just took over.
            self.published = Instant::now();
        }
        drop(registry);
        self.reannounce_budget();
        if let Some(c) = self.children.as_mut() {
            c.reap();
        }
    }

    /// Offers one admitted chunk to the batch of this mode.
    fn offer(&mut self, mut inbound: Inbound) {
        // Every admitted chunk's steps were taken by an env, stale or not: the tracker sees all.
        let episodes = self.tracker.observe(&inbound);
        let report = inbound.normalizer_report.take();
        let offer = if self.opts.sync {
            self.sync_batch.offer(inbound.header.first_env, inbound.rollout)
        } else {
            self.async_batch.offer(inbound.rollout, self.version)
        };
        // Episodes count when their steps are trained on, so returns describe the data used.
        match offer {
            Offer::Taken => {
                self.pending.extend(episodes);
                // A report counts with the data trained on, so an actor's weight in the
                // statistics is its share of the batches: reports of stale or duplicate chunks
                // (which an actor could repeat without limit) are not merged.
                if let (Some(global), Some(report)) = (self.normalizer.as_mut(), report.as_ref()) {
                    global.merge(report);
                }
            }
            Offer::Stale => self.shared.counters.stale_chunks.incr(),
        }
    }
}
