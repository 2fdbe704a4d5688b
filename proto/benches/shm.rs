//! The shared-memory data plane alone: trajectory throughput (MB/s, chunks/s) from one and
//! two actor threads to the learner for 64 KiB and 1 MiB chunks, and weights
//! publish→copied-out latency to one and four actors. Every figure includes the copy in on
//! the sending side and the copy out on the receiving side, as the real callers pay both.
//!
//! A bench binary rather than criterion: throughput needs a producer thread running
//! alongside the timed loop. Run with `cargo bench -p soap-proto --bench shm`.
use std::sync::mpsc;
use std::sync::{Arc, Barrier};
use std::thread;
use std::time::{Duration, Instant};

use soap_proto::shm::{ShmActor, ShmConfig, ShmLearner};

/// Bytes each throughput measurement moves per actor.
const BYTES_PER_ACTOR: usize = 1 << 30;
/// Weights versions per latency measurement.
const WEIGHT_ROUNDS: usize = 300;

fn config(name: &str) -> ShmConfig {
    let mut cfg = ShmConfig::new(format!("bench-{name}-{}", std::process::id()));
    cfg.max_actors = 4;
    cfg
}

/// Moves `BYTES_PER_ACTOR` from each of `actors` threads in `chunk`-byte chunks.
fn throughput(chunk: usize, actors: usize) {
    let cfg = config(&format!("traj-{chunk}-{actors}"));
    let learner = ShmLearner::open(&cfg).expect("learner");
    let n = BYTES_PER_ACTOR / chunk;
    let start = Arc::new(Barrier::new(actors + 1));
    let senders: Vec<_> = (0..actors)
        .map(|id| {
            let (cfg, start) = (cfg.clone(), start.clone());
            thread::spawn(move || {
                let actor = ShmActor::open(&cfg).expect("actor");
                let payload = vec![id as u8; chunk];
                start.wait();
                for _ in 0..n {
                    actor.send_chunk(&payload).expect("send");
                }
            })
        })
        .collect();
    start.wait();
    let t0 = Instant::now();
    let mut buf = Vec::with_capacity(chunk);
    let mut got = 0;
    while got < n * actors {
        if learner.recv_chunk(&mut buf).expect("recv") {
            got += 1;
        } else {
            learner.wait(Duration::from_millis(10)).expect("wait");
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    for s in senders {
        s.join().expect("sender");
    }
    let mb = (got * chunk) as f64 / 1e6;
    println!(
        "traj  {:>5} KiB x {actors} actor(s): {:>8.0} MB/s  {:>9.0} chunks/s",
        chunk >> 10,
        mb / secs,
        got as f64 / secs
    );
}

/// Publishes `WEIGHT_ROUNDS` versions of `size` bytes and times each until all `actors`
/// have copied it out.
fn weights_latency(size: usize, actors: usize) {
    let cfg = config(&format!("w-{size}-{actors}"));
    let learner = ShmLearner::open(&cfg).expect("learner");
    let (done_tx, done_rx) = mpsc::channel::<()>();
    // Publish only once every actor subscribed: a late joiner would get the current
    // version only at the learner's next `wait`/`cleanup_dead_nodes`, which this loop lacks.
    let subscribed = Arc::new(Barrier::new(actors + 1));
    let readers: Vec<_> = (0..actors)
        .map(|_| {
            let (cfg, done_tx, subscribed) = (cfg.clone(), done_tx.clone(), subscribed.clone());
            thread::spawn(move || {
                let actor = ShmActor::open(&cfg).expect("actor");
                subscribed.wait();
                let mut buf = Vec::with_capacity(size);
                let mut seen = 0;
                while seen < WEIGHT_ROUNDS {
                    if actor.latest_weights(&mut buf).expect("weights") {
                        seen += 1;
                        done_tx.send(()).expect("report");
                    } else {
                        thread::yield_now();
                    }
                }
            })
        })
        .collect();
    subscribed.wait();
    let payload = vec![7u8; size];
    let mut lat = Vec::with_capacity(WEIGHT_ROUNDS);
    for _ in 0..WEIGHT_ROUNDS {
        let t0 = Instant::now();
        learner.publish_weights(&payload).expect("publish");
        for _ in 0..actors {
            done_rx.recv().expect("reader");
        }
        lat.push(t0.elapsed());
    }
    for r in readers {
        r.join().expect("reader");
    }
    lat.sort();
    let pct = |p: f64| lat[((lat.len() - 1) as f64 * p) as usize].as_secs_f64() * 1e6;
    println!(
        "weights {:>5} KiB -> {actors} actor(s): p50 {:>7.1} us  p99 {:>7.1} us",
        size >> 10,
        pct(0.5),
        pct(0.99)
    );
}

fn main() {
    for chunk in [64 << 10, 1 << 20] {
        for actors in [1, 2] {
            throughput(chunk, actors);
        }
    }
    for size in [64 << 10, 1 << 20] {
        for actors in [1, 4] {
            weights_latency(size, actors);
        }
    }
}
