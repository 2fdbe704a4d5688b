//! The gRPC data plane alone, no training: trajectory MB/s and chunks/s over loopback
//! client streaming for ~64 KiB and ~1 MiB chunks, and weights broadcast latency
//! (publish → received by each of 4 `SubscribeWeights` streams), p50/p99.
//!
//! The server is the learner's own: [`LearnerService`] over a [`Shared`] built as
//! `serve::trainer` builds it, on a 2-worker tokio runtime with the same decoding limit. Only the
//! trainer is replaced, by a thread that drains the chunk queue and discards. Everything runs
//! twice: with Nagle on the accepted sockets (plain `TcpListenerStream`, as `run_server` served
//! before aed9c82) and with `TCP_NODELAY` on them (as it serves now, `TcpIncoming::with_nodelay`);
//! the first is ~10x slower, which is why that commit matters. So each trajectory
//! figure includes everything a real chunk pays before training: client-side clone + protobuf
//! encode, HTTP/2 over loopback, decode, token-free auth, registry lookup, full validation
//! (shapes, finiteness, probabilities, ζ/ψ sums) and the decode into a `Rollout`.
//! Weights latency includes the `watch` fan-out, one protobuf encode per subscriber, HTTP/2 and
//! decode on the client; "+decode" adds the actor's safetensors → tensors step.
//!
//! A CPU breakdown per chunk (clone, protobuf encode/decode, `admit`) shows the ceiling without
//! the network. The shared-memory counterpart is `cargo bench -p soap-proto --bench shm`.
//! Run with `cargo bench -p soap-train --bench transport`.
use prost::Message;
use soap_common::config::{Algo, ConfigLayers};
use soap_envs::{make_env, Environment};
use soap_proto::chunk::ChunkSpec;
use soap_proto::learner_server::LearnerServer;
use soap_proto::{EnvSpec, RegisterRequest, RunInfo, TrajectoryChunk, Transport, Weights, WeightsRequest};
use soap_train::agent::Agent;
use soap_train::serve::counters::Counters;
use soap_train::serve::registry::Registry;
use soap_train::serve::service::LearnerService;
use soap_train::serve::{Inbound, Progress, Shared};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::{mpsc, watch};

/// Bytes each throughput measurement moves per client stream.
const BYTES_PER_STREAM: usize = 512 << 20;
/// Weights versions per latency measurement.
const WEIGHT_ROUNDS: usize = 300;
/// Time between two versions (well above the latency, so every version is delivered).
const WEIGHT_GAP: Duration = Duration::from_millis(5);
/// Largest message either side accepts (the learner's default --max-chunk-mib is 16).
const MAX_MSG: usize = 16 << 20;
/// Options n (the paper's SOAP default), steps per chunk (ppo.n_steps).
const N_OPTIONS: usize = 4;
const CHUNK_STEPS: usize = 64;

struct Server {
    shared: Arc<Shared>,
    url: String,
    drained: Arc<AtomicU64>,
    _runtime: tokio::runtime::Runtime,
}

/// The learner's service on 127.0.0.1:0 for corridor-l20 SOAP (async registry: any env count),
/// with a draining "trainer".
fn start_server(nodelay: bool) -> Server {
    let (shared, mut chunk_rx) = shared_state();
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .thread_name("learner-grpc")
        .build()
        .expect("runtime");
    let url = serve(&runtime, &shared, nodelay);
    let drained = Arc::new(AtomicU64::new(0));
    let d = Arc::clone(&drained);
    // The trainer's place: take each validated chunk off the queue and drop it.
    std::thread::spawn(move || {
        while let Some(inbound) = chunk_rx.blocking_recv() {
            d.fetch_add(inbound.rollout.shape.len() as u64, Ordering::Relaxed);
        }
    });
    Server {
        shared,
        url,
        drained,
        _runtime: runtime,
    }
}

/// The service's shared state for corridor-l20 SOAP at version 0, and the queue its validated
/// chunks arrive on.
fn shared_state() -> (Arc<Shared>, mpsc::Receiver<Inbound>) {
    let config = ConfigLayers::new()
        .flag("env", "corridor-l20")
        .flag("algo", "soap")
        .build()
        .expect("config");
    assert_eq!(config.algo, Algo::Soap);
    let probe = make_env(&config.env).expect("env");
    let (obs, act) = (probe.observation_space(), probe.action_space());
    let spec = ChunkSpec {
        n_options: N_OPTIONS,
        obs_dim: obs.raw_dim(),
        act_dim: act.raw_dim(),
        n_actions: Some(2),
        chunk_steps: CHUNK_STEPS,
        normalize: false,
        state_dim: 0,
        state_one_hot: false,
        frame_stack: 0,
        games: false,
    };
    let agent = Agent::new(&config, obs, act, None).expect("agent");
    let weights = agent.weights_bytes().expect("weights");
    let info = RunInfo {
        run_id: "bench-transport".into(),
        env: Some(EnvSpec {
            env_id: config.env.clone(),
            obs_dim: spec.obs_dim as u32,
            act_dim: spec.act_dim as u32,
            n_actions: 2,
            n_options: N_OPTIONS as u32,
        }),
        shm_prefix: String::new(),
        sync: false,
        chunk_steps: CHUNK_STEPS as u32,
        total_envs: 0,
        max_chunk_bytes: MAX_MSG as u64,
        ..Default::default()
    };
    let queue = 8;
    let (chunk_tx, chunk_rx) = mpsc::channel::<Inbound>(queue);
    let (weights_tx, _) = watch::channel(Arc::new(Weights {
        version: 0,
        safetensors: weights.into(),
        finished: false,
        ..Default::default()
    }));
    let counters = Arc::new(Counters::default());
    let shared = Arc::new(Shared {
        info,
        config: config.clone(),
        config_wire: soap_proto::TrainConfig::from(&config),
        spec,
        token: None,
        registry: Mutex::new(Registry::new(0, false, Arc::clone(&counters))),
        counters,
        progress: Mutex::new(Progress::default()),
        version: AtomicU64::new(0),
        chunks: chunk_tx,
        queue_capacity: queue,
        decoded_budget: soap_train::serve::decoded_budget::DecodedBudget::new(
            soap_train::serve::decoded_budget::MAX_WAITING_DECODED_BYTES,
        ),
        weights: weights_tx,
        finished: AtomicBool::new(false),
    });
    (shared, chunk_rx)
}

/// Serves `shared` over gRPC on 127.0.0.1:0 on `runtime`; returns the URL.
fn serve(runtime: &tokio::runtime::Runtime, shared: &Arc<Shared>, nodelay: bool) -> String {
    let listener = runtime
        .block_on(tokio::net::TcpListener::bind("127.0.0.1:0"))
        .expect("bind");
    let url = format!("http://{}", listener.local_addr().expect("addr"));
    let service = LearnerServer::new(LearnerService::new(Arc::clone(shared)))
        .max_decoding_message_size(MAX_MSG)
        .max_encoding_message_size(usize::MAX);
    // `nodelay == false`: accepted sockets as they come (Nagle on), as `run_server` did before
    // aed9c82; `true`: as it does now. SOAP_BENCH_WINDOW_MIB=N tries larger HTTP/2 windows.
    let window: Option<u32> = std::env::var("SOAP_BENCH_WINDOW_MIB")
        .ok()
        .and_then(|v| v.parse().ok())
        .map(|m: u32| m << 20);
    let incoming = tokio_stream::StreamExt::map(tokio_stream::wrappers::TcpListenerStream::new(listener), move |s| {
        if let Ok(s) = &s {
            if nodelay {
                let _ = s.set_nodelay(true);
            }
        }
        s
    });
    println!(
        "server: tcp_nodelay {nodelay}, HTTP/2 window {}",
        window.map_or("default".to_string(), |w| format!("{} MiB", w >> 20))
    );
    runtime.spawn(
        tonic::transport::Server::builder()
            .initial_stream_window_size(window)
            .initial_connection_window_size(window)
            .add_service(service)
            .serve_with_incoming(incoming),
    );
    url
}

/// A valid chunk of `n_envs` × CHUNK_STEPS steps for an actor registered at `first_env`.
fn chunk(spec: &ChunkSpec, actor_id: u64, first_env: usize, n_envs: usize) -> TrajectoryChunk {
    let steps = n_envs * CHUNK_STEPS;
    let n = spec.n_options;
    let uniform = 1.0 / n as f32;
    TrajectoryChunk {
        actor_id,
        seq: 0,
        version: 0,
        first_env: first_env as u32,
        n_envs: n_envs as u32,
        n_steps: CHUNK_STEPS as u32,
        obs: (0..steps * spec.obs_dim).map(|i| (i % 7) as f32 * 0.25).collect(),
        actions: (0..steps * spec.act_dim).map(|i| (i % 2) as f32).collect(),
        reward: (0..steps).map(|i| if i % 21 == 20 { 1.0 } else { 0.0 }).collect(),
        terminated: (0..steps).map(|i| (i % 21 == 20) as u8).collect(),
        truncated: std::iter::repeat_n(0, steps).collect(),
        zeta: vec![uniform; steps * n],
        log_pi: vec![-0.693; steps * n],
        psi: vec![uniform; steps * n * n],
        value: vec![0.1; steps * n],
        value_next: vec![0.1; steps * n],
        ..Default::default()
    }
}

fn client_runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("client runtime")
}

/// `streams` concurrent client streams (each its own connection and thread, as separate actor
/// processes would be) sending chunks of about `target` bytes.
fn throughput(server: &Server, target: usize, streams: usize) {
    let spec = server.shared.spec.clone();
    let probe = chunk(&spec, 0, 0, 1);
    let per_env = probe.encoded_len();
    let n_envs = (target / per_env).max(1);
    let bytes = chunk(&spec, 0, 0, n_envs).encoded_len();
    let n_chunks = BYTES_PER_STREAM / bytes;
    let before = server.drained.load(Ordering::Relaxed);
    let barrier = Arc::new(std::sync::Barrier::new(streams + 1));
    let handles: Vec<_> = (0..streams)
        .map(|_| {
            let (url, spec, barrier) = (server.url.clone(), spec.clone(), Arc::clone(&barrier));
            std::thread::spawn(move || {
                let rt = client_runtime();
                rt.block_on(async move {
                    let mut client = soap_proto::client::connect(&url, None, None, MAX_MSG)
                        .await
                        .expect("connect");
                    let reg = client
                        .register(RegisterRequest {
                            name: "bench".into(),
                            host: "127.0.0.1".into(),
                            env_id: "corridor-l20".into(),
                            n_envs: n_envs as u32,
                            transport: Transport::Grpc as i32,
                        })
                        .await
                        .expect("register")
                        .into_inner();
                    let template = TrajectoryChunk {
                        secret: reg.secret.clone(),
                        ..chunk(&spec, reg.actor_id, reg.first_env as usize, n_envs)
                    };
                    barrier.wait();
                    let t0 = Instant::now();
                    let outbound = tokio_stream::iter((0..n_chunks as u64).map(move |seq| TrajectoryChunk {
                        seq,
                        ..template.clone()
                    }));
                    let summary = client.stream_trajectories(outbound).await.expect("stream").into_inner();
                    assert_eq!(summary.accepted, n_chunks as u64, "every chunk accepted");
                    t0.elapsed()
                })
            })
        })
        .collect();
    barrier.wait();
    let t0 = Instant::now();
    let per_stream: Vec<Duration> = handles.into_iter().map(|h| h.join().expect("client")).collect();
    let wall = t0.elapsed().as_secs_f64();
    let total_chunks = (n_chunks * streams) as f64;
    let mb = total_chunks * bytes as f64 / 1e6;
    let steps = server.drained.load(Ordering::Relaxed) - before;
    let slowest = per_stream.iter().max().expect("a stream").as_secs_f64();
    println!(
        "grpc trajectories  chunk {:>8} B ({:>3} envs x {CHUNK_STEPS} steps)  streams {streams}: {:>7.0} MB/s  {:>7.0} chunks/s  {:>9.0} env steps/s  ({} chunks in {:.2} s, slowest stream {:.2} s, {} steps drained)",
        bytes,
        n_envs,
        mb / wall,
        total_chunks / wall,
        steps as f64 / wall,
        total_chunks,
        wall,
        slowest,
        steps
    );
}

/// What one subscriber saw: each version's number above `start_version` with the time it
/// arrived, and the times it was decoded.
type Deliveries = (Vec<(u64, Instant)>, Vec<Instant>);

/// A thread subscribed to the weights stream as actor `actor_id`: once live it waits at
/// `ready`, then records each version's arrival (and decode, with `decode`) until
/// WEIGHT_ROUNDS versions past `start_version`.
fn subscriber(
    url: String,
    actor_id: u64,
    start_version: u64,
    decode: bool,
    ready: Arc<std::sync::Barrier>,
) -> std::thread::JoinHandle<Deliveries> {
    std::thread::spawn(move || {
        client_runtime().block_on(async move {
            let mut client = soap_proto::client::connect(&url, None, None, 64 << 20)
                .await
                .expect("connect");
            let mut stream = client
                .subscribe_weights(WeightsRequest { actor_id })
                .await
                .expect("subscribe")
                .into_inner();
            // The current version arrives first: the stream is live.
            let _ = stream.message().await.expect("first weights");
            ready.wait();
            let mut got = Vec::with_capacity(WEIGHT_ROUNDS);
            let mut decoded = Vec::with_capacity(WEIGHT_ROUNDS);
            while let Some(w) = stream.message().await.expect("weights") {
                let at = Instant::now();
                if decode {
                    let _ = soap_proto::weights::decode(&w.safetensors).expect("decode");
                }
                got.push((w.version - start_version, at));
                decoded.push(Instant::now());
                if w.finished || w.version - start_version >= WEIGHT_ROUNDS as u64 {
                    break;
                }
            }
            (got, decoded)
        })
    })
}

/// Publishes WEIGHT_ROUNDS versions of `payload` bytes (0 = the real agent's weights) to
/// `subscribers` streams; prints publish→received percentiles over all deliveries.
fn weights_latency(server: &Server, subscribers: usize, payload: usize) {
    let shared = &server.shared;
    let base = shared.weights.borrow().safetensors.clone();
    let bytes = if payload == 0 {
        base.clone()
    } else {
        vec![7u8; payload].into()
    };
    let decode = payload == 0;
    let start_version = shared.version.load(Ordering::SeqCst);
    let published: Arc<Mutex<Vec<Option<Instant>>>> = Arc::new(Mutex::new(vec![None; WEIGHT_ROUNDS + 1]));
    let ready = Arc::new(std::sync::Barrier::new(subscribers + 1));
    let handles: Vec<_> = (0..subscribers)
        .map(|i| subscriber(server.url.clone(), i as u64, start_version, decode, Arc::clone(&ready)))
        .collect();
    ready.wait();
    for k in 1..=WEIGHT_ROUNDS {
        let v = start_version + k as u64;
        published.lock().unwrap()[k] = Some(Instant::now());
        shared.version.store(v, Ordering::SeqCst);
        shared.weights.send_replace(Arc::new(Weights {
            version: v,
            safetensors: bytes.clone(),
            finished: false,
            ..Default::default()
        }));
        std::thread::sleep(WEIGHT_GAP);
    }
    let published = published.lock().unwrap().clone();
    let (mut lat, mut lat_dec, mut delivered) = (Vec::new(), Vec::new(), 0usize);
    for h in handles {
        let (got, decoded) = h.join().expect("subscriber");
        delivered += got.len();
        for ((k, at), dec) in got.iter().zip(&decoded) {
            if let Some(p) = published[*k as usize] {
                lat.push(at.duration_since(p).as_secs_f64() * 1e6);
                lat_dec.push(dec.duration_since(p).as_secs_f64() * 1e6);
            }
        }
    }
    let pct = |v: &mut Vec<f64>, q: f64| {
        v.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
        v[((v.len() - 1) as f64 * q).round() as usize]
    };
    let label = if payload == 0 {
        format!("agent weights {} B", bytes.len())
    } else {
        format!("synthetic {} B", bytes.len())
    };
    print!(
        "grpc weights  {label:<24} -> {subscribers} subscribers: received p50 {:>6.0} us  p99 {:>6.0} us  max {:>6.0} us",
        pct(&mut lat, 0.5),
        pct(&mut lat, 0.99),
        pct(&mut lat, 1.0)
    );
    if decode {
        print!(
            "  | +decode p50 {:>6.0} us  p99 {:>6.0} us",
            pct(&mut lat_dec, 0.5),
            pct(&mut lat_dec, 0.99)
        );
    }
    println!("  ({delivered}/{} deliveries)", WEIGHT_ROUNDS * subscribers);
}

/// Where a chunk's time goes, one thread, no network: clone (the actor's encode from its
/// rollout is a copy too), protobuf encode, protobuf decode, and `admit` (registry, validation,
/// decode into a `Rollout`), in µs per chunk and MB/s.
fn breakdown(server: &Server, target: usize) {
    let spec = server.shared.spec.clone();
    let n_envs = (target / chunk(&spec, 0, 0, 1).encoded_len()).max(1);
    let granted = server
        .shared
        .registry
        .lock()
        .unwrap()
        .register("breakdown".into(), "local".into(), Transport::Grpc, n_envs)
        .expect("register");
    let template = TrajectoryChunk {
        secret: granted.secret.to_vec().into(),
        ..chunk(&spec, granted.id, granted.first_env, n_envs)
    };
    let mut seq = 0;
    let bytes = template.encoded_len();
    let reps = (256 << 20) / bytes;
    let time = |f: &mut dyn FnMut()| {
        let t0 = Instant::now();
        for _ in 0..reps {
            f();
        }
        t0.elapsed().as_secs_f64() / reps as f64
    };
    let clone = time(&mut || drop(std::hint::black_box(template.clone())));
    let encoded = template.encode_to_vec();
    let encode = time(&mut || drop(std::hint::black_box(template.encode_to_vec())));
    let decode = time(&mut || {
        drop(std::hint::black_box(
            TrajectoryChunk::decode(encoded.as_slice()).expect("decode"),
        ))
    });
    let admit = time(&mut || {
        let mut c = template.clone();
        // Each seq once: a replay is refused.
        seq += 1;
        c.seq = seq;
        drop(std::hint::black_box(
            soap_train::serve::admit(&server.shared, c, Transport::Grpc).expect("admit"),
        ))
    }) - clone;
    let row = |name: &str, s: f64| format!("{name} {:>6.0} us ({:>5.0} MB/s)", s * 1e6, bytes as f64 / s / 1e6);
    println!(
        "cpu per chunk {bytes:>8} B, 1 thread:  {}  {}  {}  {}",
        row("clone", clone),
        row("encode", encode),
        row("decode", decode),
        row("admit(validate+to Rollout)", admit)
    );
}

fn main() {
    // As the binaries do (docs/performance.md): candle single-threaded.
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        std::env::set_var("RAYON_NUM_THREADS", "1");
    }
    // `cargo bench` passes --bench; nothing to parse.
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "transport bench (gRPC, loopback, learner's LearnerService; load {})",
        load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
    );
    // First with Nagle on the accepted sockets (the learner before aed9c82), then with
    // TCP_NODELAY on them (the learner now; the actor's client side sets it too).
    for nodelay in [false, true] {
        let server = start_server(nodelay);
        for (target, streams) in [(64 << 10, 1), (64 << 10, 2), (1 << 20, 1), (1 << 20, 2)] {
            throughput(&server, target, streams);
        }
        if nodelay {
            for target in [64 << 10, 1 << 20] {
                breakdown(&server, target);
            }
        }
        weights_latency(&server, 4, 0);
        weights_latency(&server, 4, 1 << 20);
    }
}
