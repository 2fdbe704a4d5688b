//! Bad input over gRPC: wrong shapes, NaN rewards, ζ not summing to 1, finite but huge
//! values, an unexpected normaliser report, a future version, a 100 MB chunk and a wrong token are each refused with the right status code and
//! counted in `Status`; the weights stay unchanged and the learner keeps serving (health
//! SERVING, a good chunk still accepted).
use soap_proto::client::{connect, Client};
use soap_proto::{RegisterRequest, RunInfoRequest, TrajectoryChunk, Transport, WeightsRequest};
use soap_tests::cluster::start_learner;
use soap_tests::wire::{corridor_chunk, counters, current_thread_rt, register, registration, send_chunk};
use soap_tests::{corridor_l3_soap, scratch_dir};
use std::time::Duration;
use tonic::Code;

const TOKEN: &str = "s3cret-token-for-tests";

/// Sends one chunk on a fresh stream; the call's status code and message.
async fn send(client: &mut Client, chunk: TrajectoryChunk) -> Result<(), (Code, String)> {
    send_chunk(client, chunk)
        .await
        .map_err(|s| (s.code(), s.message().to_string()))
}

/// The health service's answer for `service` ("" for the server as a whole).
async fn health_status(url: &str, service: &str) -> i32 {
    let channel = tonic::transport::Endpoint::from_shared(url.to_string())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    health
        .check(tonic_health::pb::HealthCheckRequest {
            service: service.into(),
        })
        .await
        .unwrap()
        .into_inner()
        .status
}

/// A corridor-l3 SOAP learner for a probing client (seed 1, a budget no test reaches, gRPC only,
/// actors silent for two minutes before they are lost) with `extra` flags, in scratch dir `name`.
fn probed_learner(name: &str, extra: &[&str]) -> (soap_tests::cluster::Proc, String) {
    let mut args = corridor_l3_soap(&[
        "--seed",
        "1",
        "--total-steps",
        "1000000",
        "--no-shm",
        "--actor-timeout",
        "120",
    ]);
    args.extend_from_slice(extra);
    start_learner(&scratch_dir(name), "127.0.0.1:0", &args)
}

#[test]
fn bad_chunks_are_refused_counted_and_harmless() {
    let (mut learner, url) = probed_learner("grpc-bad-input", &["--token", TOKEN]);
    current_thread_rt().block_on(async {
        let mut client = connect(&url, Some(TOKEN), None, 256 << 20).await.expect("connect");
        let info = client.get_run_info(RunInfoRequest {}).await.unwrap().into_inner();
        let t = info.chunk_steps as usize;
        let reg = registration("prober", Transport::Grpc);
        let greedy = RegisterRequest {
            n_envs: 5,
            ..reg.clone()
        };
        let err = client
            .register(greedy)
            .await
            .expect_err("more envs than the sync run has");
        assert_eq!(err.code(), Code::OutOfRange, "{}", err.message());
        let wrong_env = RegisterRequest {
            env_id: "CartPole-v1".into(),
            ..reg.clone()
        };
        assert_eq!(
            client.register(wrong_env).await.unwrap_err().code(),
            Code::InvalidArgument
        );
        let granted = client.register(reg.clone()).await.unwrap().into_inner();
        let (id, secret) = (granted.actor_id, granted.secret);
        let mut weights = client
            .subscribe_weights(WeightsRequest { actor_id: id })
            .await
            .unwrap()
            .into_inner();
        let initial = weights.message().await.unwrap().expect("current weights first");
        assert_eq!(initial.version, 0);

        // The good chunk with one field spoiled; its seq is set per case below.
        let with = |spoil: fn(&mut TrajectoryChunk)| {
            let mut c = corridor_chunk(id, &secret, 0, t);
            spoil(&mut c);
            c
        };
        let cases: Vec<(&str, TrajectoryChunk, Code)> = vec![
            (
                "wrong shape",
                TrajectoryChunk {
                    obs: vec![1.0; t + 3],
                    ..corridor_chunk(id, &secret, 0, t)
                },
                Code::InvalidArgument,
            ),
            ("NaN reward", with(|c| c.reward[5] = f32::NAN), Code::InvalidArgument),
            ("zeta sum", with(|c| c.zeta[0] = 0.9), Code::InvalidArgument),
            (
                "finite but huge log_pi",
                with(|c| c.log_pi[2] = -1e30),
                Code::InvalidArgument,
            ),
            ("huge reward", with(|c| c.reward[0] = 3e38), Code::InvalidArgument),
            (
                "normaliser report in a run that does not normalise",
                TrajectoryChunk {
                    normalizer_report: Some(soap_proto::NormStats::default()),
                    ..corridor_chunk(id, &secret, 0, t)
                },
                Code::InvalidArgument,
            ),
            (
                "frames in a run without frame stacks",
                TrajectoryChunk {
                    obs: Vec::new(),
                    frames: vec![1u8; t * 5].into(),
                    ..corridor_chunk(id, &secret, 0, t)
                },
                Code::InvalidArgument,
            ),
            (
                "frames and obs both",
                with(|c| c.frames = vec![1u8; 5].into()),
                Code::InvalidArgument,
            ),
            (
                "game_over in a run whose env reports no games",
                with(|c| c.game_over = c.terminated.clone()),
                Code::InvalidArgument,
            ),
            (
                "future version",
                TrajectoryChunk {
                    version: 7,
                    ..corridor_chunk(id, &secret, 0, t)
                },
                Code::InvalidArgument,
            ),
            (
                "100 MB",
                TrajectoryChunk {
                    obs: vec![0.5; 25 << 20],
                    ..corridor_chunk(id, &secret, 0, t)
                },
                Code::ResourceExhausted,
            ),
        ];
        let mut rejected = 0;
        for (seq, (what, mut chunk, code)) in cases.into_iter().enumerate() {
            // Fresh sequence numbers, so each is refused for its own fault, not as a replay.
            chunk.seq = seq as u64;
            let err = send(&mut client, chunk).await.expect_err(what);
            assert_eq!(err.0, code, "{what}: {}", err.1);
            if code == Code::InvalidArgument {
                assert!(
                    err.1.starts_with(&format!("chunk {seq} from actor {id}: ")),
                    "{what}: {}",
                    err.1
                );
            }
            rejected += 1;
            let (r, _, version) = counters(&mut client).await;
            assert_eq!(r, rejected, "{what} counted");
            assert_eq!(version, 0, "{what}: nothing was trained");
        }

        // A wrong token, on a data call and on a control call.
        let mut intruder = connect(&url, Some("wrong"), None, 1 << 20).await.unwrap();
        let err = send(&mut intruder, corridor_chunk(id, &secret, 0, t))
            .await
            .expect_err("wrong token");
        assert_eq!(err.0, Code::Unauthenticated);
        let err = intruder.register(reg).await.expect_err("wrong token register");
        assert_eq!(err.code(), Code::Unauthenticated);
        let mut anonymous = connect(&url, None, None, 1 << 20).await.unwrap();
        assert_eq!(
            anonymous.get_run_info(RunInfoRequest {}).await.unwrap_err().code(),
            Code::Unauthenticated
        );
        let (_, unauth, _) = counters(&mut client).await;
        assert_eq!(unauth, 3);

        // Still serving: health, and a good chunk is accepted and trained on (corridor runs
        // one env, so one chunk is one update); only then do the weights change.
        let serving = tonic_health::pb::health_check_response::ServingStatus::Serving as i32;
        assert_eq!(health_status(&url, "").await, serving);
        assert_eq!(health_status(&url, "soap.v1.Learner").await, serving);
        let good = corridor_chunk(id, &secret, 100, t);
        send(&mut client, good).await.expect("a good chunk is accepted");
        let next = tokio::time::timeout(Duration::from_secs(30), weights.message())
            .await
            .expect("new weights")
            .unwrap()
            .unwrap();
        assert_eq!(next.version, 1);
        assert_ne!(next.safetensors, initial.safetensors);
        let (r, _, _) = counters(&mut client).await;
        assert_eq!(r, rejected, "the good chunk is not counted as rejected");
    });
    assert_eq!(learner.stop(), Some(0));
}

/// On the shared-memory path there is no caller to answer: bad payloads (undecodable bytes, a
/// NaN reward) are dropped and counted, and a good chunk after them still trains.
#[test]
fn bad_shm_chunks_are_dropped_and_counted() {
    use prost::Message;
    use soap_proto::shm::{ShmActor, ShmConfig};
    let dir = scratch_dir("shm-bad-input");
    let args = corridor_l3_soap(&["--seed", "1", "--total-steps", "1000000", "--actor-timeout", "120"]);
    let (mut learner, url) = start_learner(&dir, "127.0.0.1:0", &args);
    current_thread_rt().block_on(async {
        let mut client = connect(&url, None, None, 256 << 20).await.expect("connect");
        let info = client.get_run_info(RunInfoRequest {}).await.unwrap().into_inner();
        let t = info.chunk_steps as usize;
        let shm = ShmActor::open(&ShmConfig::for_run(info.run_id.clone(), info.max_chunk_bytes as usize))
            .expect("shm on the learner's host");
        let (id, secret) = register(&mut client, "shm-prober", Transport::Shm).await;
        shm.send_chunk(b"definitely not protobuf \xff\xff\xff").unwrap();
        let mut nan = corridor_chunk(id, &secret, 0, t);
        nan.reward[1] = f32::NAN;
        shm.send_chunk(&nan.encode_to_vec()).unwrap();
        let deadline = std::time::Instant::now() + Duration::from_secs(20);
        while counters(&mut client).await.0 < 2 {
            assert!(std::time::Instant::now() < deadline, "bad shm chunks not counted");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        assert_eq!(counters(&mut client).await, (2, 0, 0), "both dropped, nothing trained");
        let good = corridor_chunk(id, &secret, 1, t);
        shm.send_chunk(&good.encode_to_vec()).unwrap();
        while counters(&mut client).await.2 < 1 {
            assert!(
                std::time::Instant::now() < deadline,
                "the good shm chunk was not trained on"
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        assert_eq!(counters(&mut client).await.0, 2);
    });
    assert_eq!(learner.stop(), Some(0));
}

/// The next weights version on `weights`, within 30 s.
async fn next(weights: &mut tonic::Streaming<soap_proto::Weights>) -> soap_proto::Weights {
    tokio::time::timeout(Duration::from_secs(30), weights.message())
        .await
        .expect("new weights")
        .unwrap()
        .unwrap()
}

/// A normaliser report counts only with a chunk that is trained on: in a sync run that
/// normalises, a report riding on a stale chunk (an old version, which an actor could repeat
/// without limit) does not reach the statistics the learner broadcasts; one on a chunk that
/// fills the batch does, with exactly its count.
#[test]
fn normaliser_reports_count_only_with_chunks_trained_on() {
    let (mut learner, url) = probed_learner("grpc-norm-reports", &["--sync", "--set", "ppo.normalize=true"]);
    current_thread_rt().block_on(async {
        let mut client = connect(&url, None, None, 256 << 20).await.expect("connect");
        let info = client.get_run_info(RunInfoRequest {}).await.unwrap().into_inner();
        let (t, obs_dim) = (info.chunk_steps as usize, info.env.unwrap().obs_dim as usize);
        let (id, secret) = register(&mut client, "reporter", Transport::Grpc).await;
        let mut weights = client
            .subscribe_weights(WeightsRequest { actor_id: id })
            .await
            .unwrap()
            .into_inner();
        let obs_count = |w: &soap_proto::Weights| w.normalizer.as_ref().unwrap().obs.as_ref().unwrap().count;
        let initial = weights.message().await.unwrap().expect("current weights first");
        let c0 = obs_count(&initial);
        // A chunk of version `version` whose report counts `t` observations of mean 0.5.
        let reported = |seq: u64, version: u64| {
            let rms = |dim: usize| soap_proto::RunningMeanStd {
                count: t as f64,
                mean: vec![0.5; dim],
                var: vec![0.25; dim],
            };
            TrajectoryChunk {
                version,
                raw_reward: vec![0.0; t],
                normalizer_report: Some(soap_proto::NormStats {
                    obs: Some(rms(obs_dim)),
                    ret: Some(rms(1)),
                }),
                ..corridor_chunk(id, &secret, seq, t)
            }
        };
        send(&mut client, reported(0, 0)).await.expect("the first chunk");
        let v1 = next(&mut weights).await;
        assert_eq!(v1.version, 1);
        assert_eq!(obs_count(&v1), c0 + t as f64, "the trained chunk's report is merged");
        // Stale: version 0 again, admitted (it is well formed) but not trained on.
        send(&mut client, reported(1, 0))
            .await
            .expect("a stale chunk is admitted");
        send(&mut client, reported(2, 0))
            .await
            .expect("a stale chunk is admitted");
        send(&mut client, reported(3, 1)).await.expect("the chunk of version 1");
        let v2 = next(&mut weights).await;
        assert_eq!(v2.version, 2);
        assert_eq!(
            obs_count(&v2),
            c0 + 2.0 * t as f64,
            "only the two chunks trained on count, not the stale ones"
        );
    });
    assert_eq!(learner.stop(), Some(0));
}
