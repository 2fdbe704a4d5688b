//! The shared-memory data plane's traps, one test each: no silent loss, late weights
//! subscribers, size limits, missing runs, and dead peers (threads and `kill -9`'d child
//! processes). Every test uses its own run id so tests can run in parallel.

use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use soap_proto::shm::{ShmActor, ShmConfig, ShmError, ShmLearner};

/// Set in a re-executed copy of this test binary to make [`child_process_role`] act.
const CHILD_ENV: &str = "SOAP_SHM_TEST_CHILD";
/// Longest a test waits for anything before failing instead of hanging.
const PATIENCE: Duration = Duration::from_secs(20);

/// A run id unique to this process and call, so parallel tests never share services.
fn run_id(test: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!("t-{test}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed))
}

fn config(test: &str) -> ShmConfig {
    let mut cfg = ShmConfig::new(run_id(test));
    cfg.max_actors = 4;
    cfg.send_timeout = Duration::from_secs(5);
    cfg
}

/// A chunk whose bytes say who sent it, its sequence number and its length.
fn chunk(actor: u8, seq: u32, len: usize) -> Vec<u8> {
    let mut out: Vec<u8> = (0..len)
        .map(|i| (i as u8).wrapping_mul(31).wrapping_add(actor))
        .collect();
    out[0] = actor;
    out[1..5].copy_from_slice(&seq.to_le_bytes());
    out
}

/// Checks a chunk built by [`chunk`] and returns (actor, seq).
fn parse(bytes: &[u8]) -> (u8, u32) {
    let actor = bytes[0];
    let seq = u32::from_le_bytes(bytes[1..5].try_into().unwrap());
    let expected = chunk(actor, seq, bytes.len());
    assert!(
        bytes == expected.as_slice(),
        "corrupt chunk from actor {actor} seq {seq}"
    );
    (actor, seq)
}

/// Receives `n` chunks, waiting on the learner's wake-up event, or panics after [`PATIENCE`].
fn recv_n(learner: &ShmLearner, n: usize) -> Vec<Vec<u8>> {
    let deadline = Instant::now() + PATIENCE;
    let mut got = Vec::new();
    let mut buf = Vec::new();
    while got.len() < n {
        assert!(Instant::now() < deadline, "received {} of {n} chunks", got.len());
        if learner.recv_chunk(&mut buf).unwrap() {
            got.push(buf.clone());
        } else {
            learner.wait(Duration::from_millis(50)).unwrap();
        }
    }
    got
}

/// Re-executes this test binary running only [`child_process_role`] as `role`.
fn spawn_child(role: &str, cfg: &ShmConfig) -> Child {
    Command::new(std::env::current_exe().unwrap())
        .args(["--exact", "child_process_role", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, format!("{role}:{}", cfg.run_id))
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

/// Sizes cycling from 4 KB to 10 MB, so growing and shrinking slices are exercised.
const SIZES: [usize; 5] = [4 << 10, 64 << 10, 5, 1 << 20, 10 << 20];

#[test]
fn two_actor_threads_deliver_every_chunk_in_order() {
    let cfg = config("roundtrip");
    let learner = ShmLearner::open(&cfg).unwrap();
    assert_eq!(learner.service_prefix(), format!("soap/{}", cfg.run_id));
    let per_actor = 300u32;
    let senders: Vec<_> = (0..2u8)
        .map(|id| {
            let cfg = cfg.clone();
            thread::spawn(move || {
                let actor = ShmActor::open(&cfg).unwrap();
                for seq in 0..per_actor {
                    let len = if seq % 50 == 49 {
                        SIZES[seq as usize / 50 % 5]
                    } else {
                        4 << 10
                    };
                    actor.send_chunk(&chunk(id, seq, len.max(8))).unwrap();
                }
            })
        })
        .collect();
    let got = recv_n(&learner, 2 * per_actor as usize);
    let mut next = [0u32; 2];
    for bytes in &got {
        let (actor, seq) = parse(bytes);
        assert_eq!(seq, next[actor as usize], "actor {actor} out of order");
        next[actor as usize] += 1;
    }
    for s in senders {
        s.join().unwrap();
    }
    let mut buf = Vec::new();
    assert!(!learner.recv_chunk(&mut buf).unwrap(), "no extra chunks");
}

#[test]
fn late_weights_subscriber_gets_current_version_and_only_the_newest() {
    let cfg = config("weights");
    let learner = ShmLearner::open(&cfg).unwrap();
    learner.publish_weights(b"v1").unwrap();
    learner.publish_weights(&vec![2u8; 3 << 20]).unwrap();

    let actor = ShmActor::open(&cfg).unwrap();
    learner.cleanup_dead_nodes(); // the learner's periodic call hands history to late joiners
    let mut w = Vec::new();
    assert!(actor.latest_weights(&mut w).unwrap());
    assert_eq!(w, vec![2u8; 3 << 20]);
    assert!(!actor.latest_weights(&mut w).unwrap(), "nothing new");

    for v in 3..=7u8 {
        learner.publish_weights(&[v; 16]).unwrap();
    }
    assert!(actor.latest_weights(&mut w).unwrap());
    assert_eq!(w, [7u8; 16]);
    assert!(!actor.latest_weights(&mut w).unwrap(), "older versions were drained");

    let too_big = vec![0u8; cfg.max_weights_bytes + 1];
    assert!(matches!(
        learner.publish_weights(&too_big),
        Err(ShmError::TooLarge { .. })
    ));
}

#[test]
fn oversize_chunk_is_an_error_and_the_limit_itself_works() {
    let mut cfg = config("oversize");
    cfg.max_chunk_bytes = 1 << 20;
    let learner = ShmLearner::open(&cfg).unwrap();
    let actor = ShmActor::open(&cfg).unwrap();
    let err = actor.send_chunk(&vec![0u8; (1 << 20) + 1]).unwrap_err();
    assert!(matches!(err, ShmError::TooLarge { len, max, .. } if len == (1 << 20) + 1 && max == 1 << 20));
    assert!(err.to_string().contains("exceeds"), "{err}");
    actor.send_chunk(&chunk(0, 0, 1 << 20)).unwrap();
    let got = recv_n(&learner, 1);
    assert_eq!(parse(&got[0]), (0, 0));
    assert_eq!(got[0].len(), 1 << 20);
}

#[test]
fn actor_open_on_missing_run_errors() {
    let cfg = config("missing");
    let err = ShmActor::open(&cfg).unwrap_err();
    assert!(matches!(err, ShmError::RunNotFound { .. }), "{err:?}");
    assert!(err.to_string().contains("gRPC"), "{err}");
}

#[test]
fn actors_beyond_the_limit_get_a_clear_error() {
    let mut cfg = config("full");
    cfg.max_actors = 1;
    let _learner = ShmLearner::open(&cfg).unwrap();
    let mut actors = Vec::new();
    let err = loop {
        match ShmActor::open(&cfg) {
            Ok(actor) => actors.push(actor),
            Err(e) => break e,
        }
        assert!(actors.len() <= 16, "no limit enforced");
    };
    assert!(matches!(err, ShmError::TooManyActors { .. }), "{err:?}");
    assert!(actors.len() > cfg.max_actors, "spares for restarts");
}

#[test]
fn handles_can_move_to_a_transport_thread() {
    fn assert_send<T: Send>() {}
    assert_send::<ShmLearner>();
    assert_send::<ShmActor>();
}

#[test]
fn second_learner_for_a_live_run_is_refused() {
    let cfg = config("inuse");
    let _learner = ShmLearner::open(&cfg).unwrap();
    let err = ShmLearner::open(&cfg).unwrap_err();
    assert!(matches!(err, ShmError::RunInUse { .. }), "{err:?}");
}

#[test]
fn dropped_learner_makes_send_fail_instead_of_losing_chunks() {
    let cfg = config("gone");
    let learner = ShmLearner::open(&cfg).unwrap();
    let actor = ShmActor::open(&cfg).unwrap();
    actor.send_chunk(&chunk(0, 0, 64)).unwrap();
    drop(learner);
    let err = actor.send_chunk(&chunk(0, 1, 64)).unwrap_err();
    assert!(matches!(err, ShmError::LearnerGone { .. }), "{err:?}");
}

#[test]
fn stalled_learner_makes_send_time_out_then_recovers() {
    let mut cfg = config("stalled");
    cfg.send_timeout = Duration::from_millis(200);
    let learner = ShmLearner::open(&cfg).unwrap();
    let actor = ShmActor::open(&cfg).unwrap();
    let started = Instant::now();
    let (sent, err) = (0..100u32)
        .find_map(|seq| actor.send_chunk(&chunk(0, seq, 256)).err().map(|e| (seq, e)))
        .expect("a learner that never reads must make sends fail");
    assert!(matches!(err, ShmError::DeliveryTimeout { .. }), "{err:?}");
    assert!(sent >= 1, "the buffer holds a few chunks first");
    assert!(started.elapsed() < Duration::from_secs(3));
    let got = recv_n(&learner, sent as usize);
    assert_eq!(parse(got.last().unwrap()), (0, sent - 1));
    actor.send_chunk(&chunk(0, sent, 256)).unwrap();
    assert_eq!(parse(&recv_n(&learner, 1)[0]), (0, sent));
}

#[test]
fn dropped_actor_does_not_block_the_learner() {
    let cfg = config("dropactor");
    let learner = ShmLearner::open(&cfg).unwrap();
    let a = ShmActor::open(&cfg).unwrap();
    let b = ShmActor::open(&cfg).unwrap();
    a.send_chunk(&chunk(0, 0, 1000)).unwrap();
    b.send_chunk(&chunk(1, 0, 1000)).unwrap();
    recv_n(&learner, 2);
    a.send_chunk(&chunk(0, 1, 1000)).unwrap();
    drop(a); // its unread chunk may be discarded by iceoryx2 (see the module docs)
    for v in 0..20u8 {
        learner.publish_weights(&[v; 100]).unwrap(); // b never reads: overwrites, no wait
    }
    for seq in 1..50 {
        b.send_chunk(&chunk(1, seq, 1000)).unwrap();
        let mut got = parse(&recv_n(&learner, 1)[0]);
        if got == (0, 1) {
            got = parse(&recv_n(&learner, 1)[0]);
        }
        assert_eq!(got, (1, seq));
    }
    learner.cleanup_dead_nodes();
}

#[test]
fn killed_actor_process_does_not_block_the_learner() {
    let cfg = config("killactor");
    let learner = ShmLearner::open(&cfg).unwrap();
    let mut child = spawn_child("actor", &cfg);
    for bytes in recv_n(&learner, 10) {
        assert_eq!(parse(&bytes).0, 9);
    }
    child.kill().unwrap();
    child.wait().unwrap();

    let started = Instant::now();
    for v in 0..20u8 {
        learner.publish_weights(&vec![v; 1 << 16]).unwrap(); // the dead actor never reads
    }
    learner.cleanup_dead_nodes();
    let other = ShmActor::open(&cfg).unwrap();
    learner.cleanup_dead_nodes(); // hands the current weights to the new actor
    for seq in 0..100 {
        other.send_chunk(&chunk(1, seq, 4096)).unwrap();
        assert_eq!(parse(&recv_n(&learner, 1)[0]), (1, seq));
    }
    let mut w = Vec::new();
    assert!(other.latest_weights(&mut w).unwrap());
    assert_eq!(w, vec![19u8; 1 << 16]);
    assert!(started.elapsed() < PATIENCE);
}

#[test]
fn killed_learner_process_does_not_hang_the_actor_and_a_restarted_one_takes_over() {
    let mut cfg = config("killlearner");
    cfg.send_timeout = Duration::from_millis(300);
    let mut child = spawn_child("learner", &cfg);
    let deadline = Instant::now() + PATIENCE;
    let actor = loop {
        match ShmActor::open(&cfg) {
            Ok(actor) => break actor,
            Err(_) if Instant::now() < deadline => thread::sleep(Duration::from_millis(20)),
            Err(e) => panic!("child learner never came up: {e}"),
        }
    };
    child.kill().unwrap();
    child.wait().unwrap();

    // The dead learner's buffer fills up, then sends fail within the timeout.
    let started = Instant::now();
    let err = (0..100u32)
        .find_map(|seq| actor.send_chunk(&chunk(0, seq, 4096)).err())
        .expect("sends to a dead learner must fail");
    assert!(
        matches!(err, ShmError::DeliveryTimeout { .. } | ShmError::LearnerGone { .. }),
        "{err:?}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(5),
        "took {:?}",
        started.elapsed()
    );

    // A restarted learner of the same run takes over the services the actor kept open.
    let learner = ShmLearner::open(&cfg).unwrap();
    actor.send_chunk(&chunk(0, 1000, 4096)).unwrap();
    assert_eq!(parse(&recv_n(&learner, 1)[0]), (0, 1000));
}

/// Not a test of its own: a re-executed copy of this binary runs it as a peer process that
/// the parent test `kill -9`s. Without [`CHILD_ENV`] it does nothing.
#[test]
fn child_process_role() {
    let Ok(spec) = std::env::var(CHILD_ENV) else {
        return;
    };
    let (role, run) = spec.split_once(':').unwrap();
    let mut cfg = config("child");
    cfg.run_id = run.to_string();
    match role {
        "actor" => {
            let actor = ShmActor::open(&cfg).unwrap();
            for seq in 0..10 {
                actor.send_chunk(&chunk(9, seq, 4096)).unwrap();
            }
            thread::sleep(PATIENCE); // killed long before
        }
        "learner" => {
            let _learner = ShmLearner::open(&cfg).unwrap();
            thread::sleep(PATIENCE);
        }
        other => panic!("unknown child role {other}"),
    }
}
