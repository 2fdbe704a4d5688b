//! A learner that hostile or broken clients cannot break, seen from outside: forged, replayed
//! and misrouted chunks, insecure start-up flags, a flood of registrations and idle streams,
//! a learner that never answers, and actors whose requests cannot be met.
use soap_proto::client::{connect, Client};
use soap_proto::{
    HeartbeatRequest, RegisterRequest, RunInfoRequest, StatusRequest, TrajectoryChunk, Transport, WeightsRequest,
};
use soap_tests::cluster::{start_learner, wait_finished};
use soap_tests::wire::{corridor_chunk as chunk, registration, send_chunk};
use soap_tests::{bin, corridor_l3_soap, scratch_dir};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tonic::Code;

const TOKEN: &str = "hardening-test-token-0123";

fn token_file(dir: &std::path::Path) -> String {
    let path = dir.join("token");
    std::fs::write(&path, format!("{TOKEN}\n")).unwrap();
    path.to_str().unwrap().to_string()
}

async fn send(client: &mut Client, c: TrajectoryChunk) -> Result<(), Code> {
    send_chunk(client, c).await.map_err(|s| s.code())
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// Another token holder cannot speak for an actor: chunks and heartbeats need the actor's own
/// secret, chunks must come over the transport it registered, and a seq is used once.
#[test]
fn forged_misrouted_and_replayed_chunks_are_refused() {
    let dir = scratch_dir("identity");
    let tf = token_file(&dir);
    let args = corridor_l3_soap(&[
        "--total-steps",
        "1000000",
        "--async",
        "--token-file",
        &tf,
        "--actor-timeout",
        "120",
    ]);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    rt().block_on(async {
        let mut client = connect(&url, Some(TOKEN), None, 256 << 20).await.unwrap();
        let t = client
            .get_run_info(RunInfoRequest {})
            .await
            .unwrap()
            .into_inner()
            .chunk_steps as usize;
        let a = client
            .register(registration("a", Transport::Grpc))
            .await
            .unwrap()
            .into_inner();
        let b = client
            .register(registration("b", Transport::Grpc))
            .await
            .unwrap()
            .into_inner();
        let c = client
            .register(registration("c", Transport::Shm))
            .await
            .unwrap()
            .into_inner();
        assert!(a.secret.len() >= 16, "a 128-bit secret");
        assert_ne!(a.secret, b.secret);

        let forged = send(&mut client, chunk(a.actor_id, &b.secret, 0, t)).await;
        assert_eq!(
            forged,
            Err(Code::Unauthenticated),
            "a chunk with another actor's secret"
        );
        let bare = send(&mut client, chunk(a.actor_id, &Default::default(), 1, t)).await;
        assert_eq!(bare, Err(Code::Unauthenticated), "a chunk without a secret");
        let misrouted = send(&mut client, chunk(c.actor_id, &c.secret, 0, t)).await;
        assert_eq!(misrouted, Err(Code::PermissionDenied), "a shm actor's chunk over gRPC");

        send(&mut client, chunk(a.actor_id, &a.secret, 5, t))
            .await
            .expect("a's own chunk");
        let replay = send(&mut client, chunk(a.actor_id, &a.secret, 5, t)).await;
        assert_eq!(replay, Err(Code::InvalidArgument), "replayed seq");
        let older = send(&mut client, chunk(a.actor_id, &a.secret, 3, t)).await;
        assert_eq!(older, Err(Code::InvalidArgument), "out-of-order seq");

        let beat = |id, secret: &prost::bytes::Bytes| HeartbeatRequest {
            actor_id: id,
            secret: secret.clone(),
            ..Default::default()
        };
        let err = client.heartbeat(beat(b.actor_id, &a.secret)).await.unwrap_err();
        assert_eq!(err.code(), Code::Unauthenticated, "a heartbeat with another's secret");
        client
            .heartbeat(beat(b.actor_id, &b.secret))
            .await
            .expect("b's own heartbeat");

        let s = client.status(StatusRequest {}).await.unwrap().into_inner();
        assert_eq!(
            s.unauthenticated_calls, 3,
            "two forged chunks and a forged heartbeat counted"
        );
        assert!(
            s.rejected_chunks >= 3,
            "misrouted and replayed chunks counted: {}",
            s.rejected_chunks
        );
        let a_row = s.actors.iter().find(|r| r.id == a.actor_id).unwrap();
        assert_eq!(a_row.chunks, 1, "only a's own chunk was accepted");
    });
    assert_eq!(l.stop(), Some(0));
}

/// Start-up refusals: one line on stderr and exit code 2.
#[test]
fn insecure_listen_and_weak_tokens_are_refused() {
    let dir = scratch_dir("insecure");
    let run = dir.join("run");
    let short = dir.join("short");
    std::fs::write(&short, "tooshort\n").unwrap();
    let base = corridor_l3_soap(&["--run-dir", run.to_str().unwrap()]);
    let refused = |extra: &[&str], env_token: Option<&str>, why: &str| {
        let mut cmd = Command::new(bin("learner"));
        cmd.args(&base).args(extra).env_remove("SOAP_TOKEN");
        if let Some(t) = env_token {
            cmd.env("SOAP_TOKEN", t);
        }
        let out = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{why}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{why}: one line: {err}");
        err.to_string()
    };
    let err = refused(&["--listen", "0.0.0.0:0"], None, "wildcard without a token");
    assert!(err.contains("--insecure"), "{err}");
    refused(
        &["--listen", "0.0.0.0:0", "--token-file", short.to_str().unwrap()],
        None,
        "short token",
    );
    refused(
        &["--listen", "127.0.0.1:0"],
        Some("soaprl-change-me"),
        "the compose example token",
    );
    refused(
        &[
            "--listen",
            "127.0.0.1:0",
            "--token",
            "0123456789abcdef",
            "--token-file",
            short.to_str().unwrap(),
        ],
        None,
        "two tokens",
    );
    // --insecure is an explicit choice; a loopback address needs no token.
    let (mut open, _) = start_learner(&run, "0.0.0.0:0", &corridor_l3_soap(&["--insecure"]));
    assert_eq!(open.stop(), Some(0));
}

fn status_cli(url: &str, extra: &[&str]) -> bool {
    Command::new(bin("learner"))
        .args(["status", "--connect", url, "--json"])
        .args(extra)
        .env_remove("SOAP_TOKEN")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .unwrap()
        .success()
}

/// With a token, Status needs it too unless `--public-status`; the CLI reads it from a file.
#[test]
fn status_is_protected_when_a_token_is_set() {
    let dir = scratch_dir("status-token");
    let tf = token_file(&dir);
    let (run, run2) = (dir.join("run"), dir.join("run2"));
    std::fs::create_dir_all(&run).unwrap();
    std::fs::create_dir_all(&run2).unwrap();
    let args = corridor_l3_soap(&["--token-file", tf.as_str()]);
    let (mut l, url) = start_learner(&run, "127.0.0.1:0", &args);
    assert!(!status_cli(&url, &[]), "status without the token");
    assert!(status_cli(&url, &["--token-file", &tf]), "status with the token file");
    assert_eq!(l.stop(), Some(0));
    let mut public = args.clone();
    public.push("--public-status");
    let (mut l, url) = start_learner(&run2, "127.0.0.1:0", &public);
    assert!(status_cli(&url, &[]), "--public-status answers without the token");
    assert_eq!(l.stop(), Some(0));
}

/// 300 idle weight streams and 3,000 registrations: registration is rate-limited, the actor
/// table stays bounded, names cannot carry terminal escapes, and Status answers in a second.
#[test]
fn status_answers_under_idle_streams_and_a_registration_flood() {
    let dir = scratch_dir("flood");
    let args = corridor_l3_soap(&["--async", "--total-steps", "1000000", "--actor-timeout", "120"]);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    rt().block_on(async {
        let mut client = connect(&url, None, None, 64 << 20).await.unwrap();
        let too_long = RegisterRequest {
            name: "x".repeat(65),
            ..registration("", Transport::Grpc)
        };
        assert_eq!(
            client.register(too_long).await.unwrap_err().code(),
            Code::InvalidArgument
        );
        let escape = registration("evil\x1b[2J\x07name\n", Transport::Grpc);
        let evil = client.register(escape).await.unwrap().into_inner().actor_id;

        let mut idle = Vec::new();
        for _ in 0..3 {
            let mut c = connect(&url, None, None, 64 << 20).await.unwrap();
            for _ in 0..100 {
                idle.push(
                    c.subscribe_weights(WeightsRequest { actor_id: 0 })
                        .await
                        .unwrap()
                        .into_inner(),
                );
            }
        }
        let mut tasks = Vec::new();
        let flood_started = Instant::now();
        for i in 0..30 {
            let mut c = connect(&url, None, None, 64 << 20).await.unwrap();
            tasks.push(tokio::spawn(async move {
                let mut codes = Vec::new();
                for j in 0..100 {
                    let r = c
                        .register(registration(&format!("flood-{i}-{j}"), Transport::Grpc))
                        .await;
                    codes.push(r.map(|_| ()).map_err(|s| s.code()));
                }
                codes
            }));
        }
        let mut accepted = 0;
        for t in tasks {
            for r in t.await.unwrap() {
                match r {
                    Ok(()) => accepted += 1,
                    Err(code) => assert_eq!(code, Code::ResourceExhausted),
                }
            }
        }
        // The documented bucket (ARCHITECTURE.md, "Authentication and transport security"): 50 a second in bursts of
        // 200. The
        // burst was full but for the one registration above, and refilled while the flood ran.
        let (rate, burst) = (50.0, 200.0);
        let allowed = burst + rate * flood_started.elapsed().as_secs_f64();
        assert!(
            f64::from(accepted) <= allowed + 1.0,
            "registrations beyond the documented rate: {accepted} of 3000 accepted, at most {allowed:.0} allowed"
        );
        assert!(
            f64::from(accepted) >= burst - 2.0,
            "the documented burst of {burst} was not granted: {accepted} accepted"
        );

        let mut fresh = connect(&url, None, None, 64 << 20).await.unwrap();
        let started = Instant::now();
        let s = fresh.status(StatusRequest {}).await.expect("status").into_inner();
        assert!(
            started.elapsed() < Duration::from_secs(1),
            "status took {:?}",
            started.elapsed()
        );
        assert!(s.actors.len() <= 1024 + 64, "{} rows", s.actors.len());
        let connected: u32 = s.actors.iter().filter(|a| a.connected).map(|a| a.envs).sum();
        let highest = s
            .actors
            .iter()
            .filter(|a| a.connected)
            .map(|a| a.first_env + a.envs)
            .max()
            .unwrap();
        assert!(
            highest <= connected,
            "env indices stay within the connected actors' envs"
        );
        let row = s.actors.iter().find(|a| a.id == evil).unwrap();
        assert_eq!(row.name, "evil[2Jname", "control characters stripped");
        drop(idle);
    });
    assert_eq!(l.stop(), Some(0));
}

/// A "learner" that accepts connections and never answers (a half-open peer): the actor gives
/// up after --give-up-after instead of hanging in its first call.
#[test]
fn actor_gives_up_on_a_learner_that_never_answers() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    std::thread::spawn(move || {
        let mut held = Vec::new();
        for conn in listener.incoming().flatten() {
            held.push(conn);
        }
    });
    let mut actor = soap_tests::cluster::start_actor(
        &format!("http://{addr}"),
        &["--transport", "grpc", "--give-up-after", "1"],
    );
    let code = actor.wait_exit(Duration::from_secs(40));
    assert!(
        matches!(code, Some(c) if c != 0),
        "the actor hung or succeeded: {code:?}"
    );
}

fn actor_output(url: &str, args: &[&str], env_token: Option<&str>) -> (Option<i32>, String) {
    let mut cmd = Command::new(bin("actor"));
    cmd.args(["--connect", url]).args(args).env_remove("SOAP_TOKEN");
    if let Some(t) = env_token {
        cmd.env("SOAP_TOKEN", t);
    }
    let mut child = cmd.stdout(Stdio::null()).stderr(Stdio::piped()).spawn().unwrap();
    let deadline = Instant::now() + Duration::from_secs(90);
    while Instant::now() < deadline {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
            return (status.code(), err);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = child.kill();
    let _ = child.wait();
    (None, String::new())
}

/// `actor --connect URL` with no flags trains a 1-env sync run; asking for more envs than the
/// run has, or the wrong token, ends the actor at once with one line and a non-zero exit.
#[test]
fn default_envs_fit_the_run_and_unfixable_errors_end_the_actor() {
    let dir = scratch_dir("default-envs");
    let tf = token_file(&dir);
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let args = corridor_l3_soap(&["--total-steps", "3000", "--no-shm", "--token-file", tf.as_str()]);
    let (mut l, url) = start_learner(&run, "127.0.0.1:0", &args);
    let (code, err) = actor_output(&url, &["--envs", "5"], Some(TOKEN));
    assert_eq!(code, Some(1), "more envs than the run has is fatal: {err}");
    assert!(err.contains("only 1") && err.trim().lines().count() == 1, "{err}");
    let (code, err) = actor_output(&url, &[], Some("wrong-token-wrong-token"));
    assert_eq!(code, Some(1), "a wrong token is fatal: {err}");
    let (code, err) = actor_output(&url, &[], Some(TOKEN));
    assert_eq!(
        code,
        Some(0),
        "no flags: the actor takes the run's one env and trains: {err}"
    );
    wait_finished(&mut l, Duration::from_secs(60), &run);
}

/// A registered sync actor that heartbeats but never sends a chunk (a hung env) loses its slots
/// after `--chunk-timeout`: a real actor adopts them and the run finishes. Its one chunk, with
/// `seq = u64::MAX`, is refused for that seq.
#[test]
fn a_sync_actor_that_sends_no_chunks_loses_its_slots_and_the_run_advances() {
    let dir = scratch_dir("chunkless");
    let args = corridor_l3_soap(&[
        "--total-steps",
        "1024",
        "--set",
        "ppo.n_envs=2",
        "--no-shm",
        "--chunk-timeout",
        "3",
    ]);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    let runtime = rt();
    let (hung_id, hung_secret) = runtime.block_on(async {
        let mut client = connect(&url, None, None, 64 << 20).await.unwrap();
        let mut req = registration("hung", Transport::Grpc);
        req.n_envs = 1;
        let r = client.register(req).await.unwrap().into_inner();
        // Refused sequence numbers: the largest, and then a replay of a used one.
        let t = 64;
        let max = send_chunk(&mut client, chunk(r.actor_id, &r.secret, u64::MAX, t))
            .await
            .unwrap_err();
        assert_eq!(max.code(), Code::InvalidArgument, "seq = u64::MAX");
        assert!(max.message().contains("largest sequence number"), "{}", max.message());
        (r.actor_id, r.secret)
    });
    // The hung actor keeps heartbeating, so only the missing chunks can reclaim its slot.
    let beating = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let beats = {
        let (url, beating) = (url.clone(), beating.clone());
        std::thread::spawn(move || {
            rt().block_on(async {
                let mut client = connect(&url, None, None, 64 << 20).await.unwrap();
                while beating.load(std::sync::atomic::Ordering::SeqCst) {
                    let beat = HeartbeatRequest {
                        actor_id: hung_id,
                        secret: hung_secret.clone(),
                        ..Default::default()
                    };
                    let _ = client.heartbeat(beat).await;
                    tokio::time::sleep(Duration::from_millis(300)).await;
                }
            })
        })
    };
    let _real = soap_tests::cluster::start_actor(&url, &["--envs", "1", "--transport", "grpc"]);
    wait_finished(&mut l, Duration::from_secs(120), &dir);
    beating.store(false, std::sync::atomic::Ordering::SeqCst);
    beats.join().unwrap();
    assert!(soap_tests::summary(&dir)["env_steps"].as_u64().unwrap() >= 1024);
}

/// Whether a Register on a new connection to `url` succeeds within 5 s (tried every 100 ms).
fn registers_within_5_s(url: &str, token: Option<&str>, ca: Option<&[u8]>) -> bool {
    let started = Instant::now();
    rt().block_on(async {
        while started.elapsed() < Duration::from_secs(5) {
            if let Ok(mut client) = connect(url, token, ca, 64 << 20).await {
                if client
                    .register(registration("after-flood", Transport::Grpc))
                    .await
                    .is_ok()
                {
                    return true;
                }
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        false
    })
}

/// 2,100 silent TCP sockets (more than the 2,048-connection cap) must not lock actors out: each
/// is closed once it has sent nothing for the first-bytes deadline, and a Register on a new
/// connection succeeds within 5 s.
#[test]
fn silent_sockets_cannot_hold_the_connection_slots() {
    let dir = scratch_dir("silent");
    let args = corridor_l3_soap(&["--async", "--total-steps", "1000000", "--no-shm"]);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    let addr = url.trim_start_matches("http://").to_string();
    // Room for the sockets in this process too (the learner raises its own limit).
    soap_tests::raise_open_files_limit(4096);
    let silent: Vec<std::net::TcpStream> = (0..2100)
        .filter_map(|_| std::net::TcpStream::connect(&addr).ok())
        .collect();
    assert!(silent.len() >= 2048, "opened {} sockets", silent.len());
    let registered = registers_within_5_s(&url, None, None);
    assert!(registered, "no Register succeeded within 5 s of 2,100 silent sockets");
    // The silent ones were closed by the learner: past what the server wrote (its HTTP/2
    // settings), a read sees the end or a reset, not a timeout.
    let mut first = &silent[0];
    first.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let mut buf = [0u8; 256];
    let closed = loop {
        match std::io::Read::read(&mut first, &mut buf) {
            Ok(0) => break true,
            Ok(_) => continue,
            Err(e) => break !matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut),
        }
    };
    assert!(closed, "a silent socket is still open");
    drop(silent);
    assert_eq!(l.stop(), Some(0));
}

/// The token is checked on the request headers, before any body: over raw HTTP/2, a chunk stream
/// without a token whose first message declares 16 MiB and then sends nothing is refused
/// UNAUTHENTICATED within a second (the learner does not wait for the body), and one that
/// streams a 100 MB body is refused UNAUTHENTICATED too, never RESOURCE_EXHAUSTED.
#[test]
fn the_token_is_checked_before_any_body_is_read() {
    const TOKEN: &str = "0123456789abcdef-before-body";
    let dir = scratch_dir("before-body");
    let args = corridor_l3_soap(&["--total-steps", "1000000", "--no-shm"]);
    std::env::set_var("SOAP_TOKEN", TOKEN);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    std::env::remove_var("SOAP_TOKEN");
    let addr = url.trim_start_matches("http://").to_string();
    rt().block_on(async {
        for declared_mib in [16u32, 100] {
            let tcp = tokio::net::TcpStream::connect(&addr).await.unwrap();
            let (mut h2, conn) = h2::client::handshake(tcp).await.unwrap();
            tokio::spawn(conn);
            let request = http::Request::post(format!("{url}/soap.v1.Learner/StreamTrajectories"))
                .header("content-type", "application/grpc")
                .header("te", "trailers")
                .body(())
                .unwrap();
            let (response, mut body) = h2.send_request(request, false).unwrap();
            // The gRPC message prefix: not compressed, then the declared length.
            let declared = declared_mib << 20;
            let mut prefix = vec![0u8];
            prefix.extend_from_slice(&declared.to_be_bytes());
            // The learner may refuse on the headers before this goes out (it resets the stream).
            let _ = body.send_data(prefix.into(), false);
            if declared_mib == 100 {
                // Stream the body in 1 MiB pieces as flow control lets through.
                tokio::spawn(async move {
                    let piece = prost::bytes::Bytes::from(vec![0u8; 1 << 20]);
                    for _ in 0..100 {
                        body.reserve_capacity(piece.len());
                        if body.send_data(piece.clone(), false).is_err() {
                            break;
                        }
                        tokio::time::sleep(Duration::from_millis(5)).await;
                    }
                });
            }
            let started = Instant::now();
            let response = tokio::time::timeout(Duration::from_secs(1), response)
                .await
                .expect("refused within a second, without waiting for the body")
                .unwrap();
            assert!(started.elapsed() < Duration::from_secs(1));
            let status = response
                .headers()
                .get("grpc-status")
                .map(|v| v.to_str().unwrap().to_string());
            assert_eq!(
                status.as_deref(),
                Some("16"),
                "{declared_mib} MiB declared: UNAUTHENTICATED (16)"
            );
        }
    });
    assert_eq!(l.stop(), Some(0));
}

/// The server holds at most 2,048 connections: with that many open and live (HTTP/2 handshakes
/// done, so the first-bytes deadline does not close them), one more is closed on accept; once
/// some close, new connections are served again.
#[test]
fn the_connection_cap_holds_and_frees() {
    let dir = scratch_dir("conn-cap");
    let args = corridor_l3_soap(&["--async", "--total-steps", "1000000", "--no-shm"]);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    let addr = url.trim_start_matches("http://").to_string();
    soap_tests::raise_open_files_limit(4096);
    rt().block_on(async {
        let open = |addr: String| async move {
            let tcp = tokio::net::TcpStream::connect(&addr).await.ok()?;
            let (h2, mut conn) = h2::client::handshake(tcp).await.ok()?;
            let mut pings = conn.ping_pong()?;
            let task = tokio::spawn(conn);
            // A live connection: the server answers a ping.
            let pong = tokio::time::timeout(Duration::from_secs(2), pings.ping(h2::Ping::opaque()));
            pong.await.ok()?.ok()?;
            Some((h2, task))
        };
        let mut held = Vec::new();
        for _ in 0..2048 {
            held.push(open(addr.clone()).await.expect("a connection under the cap"));
        }
        assert!(
            open(addr.clone()).await.is_none(),
            "the 2,049th connection is closed on accept"
        );
        for (_, task) in held.drain(..10) {
            task.abort();
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        assert!(open(addr.clone()).await.is_some(), "room again once connections close");
    });
    assert_eq!(l.stop(), Some(0));
}

/// Opens an HTTP/2 session to `addr` (h2 answers the server's pings, as a live client would)
/// and returns it with the task driving it, which ends when the server closes the connection.
async fn h2_session(
    addr: &str,
) -> (
    h2::client::SendRequest<prost::bytes::Bytes>,
    tokio::task::JoinHandle<()>,
) {
    let tcp = tokio::net::TcpStream::connect(addr).await.unwrap();
    let (h2, conn) = h2::client::handshake(tcp).await.unwrap();
    (
        h2,
        tokio::spawn(async move {
            let _ = conn.await;
        }),
    )
}

/// Sends one unary `Status` over `h2` (an empty request message), with `token` as the bearer,
/// and returns its grpc-status.
async fn h2_status(h2: &mut h2::client::SendRequest<prost::bytes::Bytes>, url: &str, token: Option<&str>) -> String {
    let mut request = http::Request::post(format!("{url}/soap.v1.Learner/Status"))
        .header("content-type", "application/grpc")
        .header("te", "trailers");
    if let Some(token) = token {
        request = request.header("authorization", format!("Bearer {token}"));
    }
    let (response, mut body) = h2.send_request(request.body(()).unwrap(), false).unwrap();
    let _ = body.send_data(prost::bytes::Bytes::from_static(&[0, 0, 0, 0, 0]), true);
    let response = response.await.unwrap();
    let (parts, mut body) = response.into_parts();
    let mut status = parts
        .headers
        .get("grpc-status")
        .map(|v| v.to_str().unwrap().to_string());
    while let Some(data) = body.data().await {
        let _ = data;
    }
    if let Ok(Some(trailers)) = body.trailers().await {
        status = status.or(trailers.get("grpc-status").map(|v| v.to_str().unwrap().to_string()));
    }
    status.unwrap_or_default()
}

/// A connection that never shows the token is closed after the learner's 10 s deadline, even
/// when it is a live HTTP/2 session answering pings or one whose request was refused
/// UNAUTHENTICATED; a connection that showed the token once stays open past it.
#[test]
fn connections_without_the_token_are_closed_after_the_deadline() {
    let dir = scratch_dir("unauthenticated");
    let token_path = token_file(&dir);
    let args = corridor_l3_soap(&[
        "--async",
        "--total-steps",
        "1000000",
        "--no-shm",
        "--token-file",
        &token_path,
    ]);
    let (mut l, url) = start_learner(&dir, "127.0.0.1:0", &args);
    let addr = url.trim_start_matches("http://").to_string();
    rt().block_on(async {
        let started = Instant::now();
        let (_idle, idle_task) = h2_session(&addr).await;
        let (mut refused, refused_task) = h2_session(&addr).await;
        assert_eq!(
            h2_status(&mut refused, &url, None).await,
            "16",
            "no token: UNAUTHENTICATED"
        );
        let (mut tokened, tokened_task) = h2_session(&addr).await;
        assert_eq!(
            h2_status(&mut tokened, &url, Some(TOKEN)).await,
            "0",
            "with the token: OK"
        );
        for (what, task) in [("an idle session", idle_task), ("a refused session", refused_task)] {
            tokio::time::timeout(Duration::from_secs(16), task)
                .await
                .unwrap_or_else(|_| panic!("{what} is still open 16 s after it connected"))
                .unwrap();
            let closed_after = started.elapsed();
            assert!(
                closed_after >= Duration::from_secs(9),
                "{what} closed after {closed_after:?}, before the deadline"
            );
        }
        assert!(!tokened_task.is_finished(), "the tokened session was closed");
        assert_eq!(
            h2_status(&mut tokened, &url, Some(TOKEN)).await,
            "0",
            "the tokened session still serves"
        );
    });
    assert_eq!(l.stop(), Some(0));
}

/// Against a TLS learner with a token: 2,100 silent TCP sockets and 50 TLS handshakes stalled
/// after a partial ClientHello cannot lock actors out (a tokened Register on a new connection
/// succeeds within 5 s), and the stalled handshakes are closed within seconds.
#[test]
fn silent_sockets_and_stalled_tls_handshakes_cannot_hold_the_slots() {
    let dir = scratch_dir("stalled-tls");
    let cert = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).expect("self-signed cert");
    let (cert_pem, key_pem) = (dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&cert_pem, cert.cert.pem()).unwrap();
    std::fs::write(&key_pem, cert.key_pair.serialize_pem()).unwrap();
    let token_path = token_file(&dir);
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let tls_args = [
        "--tls-cert",
        cert_pem.to_str().unwrap(),
        "--tls-key",
        key_pem.to_str().unwrap(),
        "--token-file",
        &token_path,
    ];
    let mut args = corridor_l3_soap(&["--async", "--total-steps", "1000000", "--no-shm"]);
    args.extend(tls_args);
    let (mut l, url) = start_learner(&run, "127.0.0.1:0", &args);
    let addr = url.trim_start_matches("http://").to_string();
    let https = url.replace("http://127.0.0.1", "https://localhost");
    soap_tests::raise_open_files_limit(4096);
    // A TLS record header announcing a 512-byte handshake message, and its first bytes only.
    let partial_hello = [0x16u8, 0x03, 0x01, 0x02, 0x00, 0x01, 0x00, 0x01, 0xfc, 0x03, 0x03];
    let stalled: Vec<std::net::TcpStream> = (0..50)
        .map(|_| {
            let mut s = std::net::TcpStream::connect(&addr).unwrap();
            std::io::Write::write_all(&mut s, &partial_hello).unwrap();
            s
        })
        .collect();
    let silent: Vec<std::net::TcpStream> = (0..2100)
        .filter_map(|_| std::net::TcpStream::connect(&addr).ok())
        .collect();
    assert!(silent.len() >= 2000, "opened {} sockets", silent.len());
    let ca = std::fs::read(&cert_pem).unwrap();
    let started = Instant::now();
    let registered = registers_within_5_s(&https, Some(TOKEN), Some(&ca));
    assert!(
        registered,
        "no tokened Register over TLS within 5 s of 2,100 silent sockets and 50 stalled handshakes"
    );
    drop(silent);
    // The stalled handshakes are closed by the learner (TLS handshake deadline, then the
    // deadline for a request with the token): a read sees the end or a reset, not a timeout.
    for mut s in &stalled {
        s.set_read_timeout(Some(Duration::from_secs(12))).unwrap();
        let mut buf = [0u8; 256];
        let closed = loop {
            match std::io::Read::read(&mut s, &mut buf) {
                Ok(0) => break true,
                Ok(_) => continue,
                Err(e) => break !matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut),
            }
        };
        assert!(closed, "a stalled TLS handshake is still open");
    }
    assert!(started.elapsed() < Duration::from_secs(20));
    assert_eq!(l.stop(), Some(0));
}
