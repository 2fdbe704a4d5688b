//! What a learner exposes besides the actor protocol: gRPC reflection (so `grpcurl` works
//! without the proto file) and TLS for the whole service.
use soap_tests::cluster::{start_actor, start_learner, wait_finished};
use soap_tests::wire::current_thread_rt;
use soap_tests::{bin, corridor_l3_soap, scratch_dir, summary};
use std::time::Duration;
use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
use tonic_reflection::pb::v1::server_reflection_request::MessageRequest;
use tonic_reflection::pb::v1::server_reflection_response::MessageResponse;
use tonic_reflection::pb::v1::ServerReflectionRequest;

#[test]
fn reflection_lists_the_learner_and_health_services() {
    let dir = scratch_dir("reflection");
    let args = corridor_l3_soap(&["--total-steps", "1000000", "--no-shm"]);
    let (mut learner, url) = start_learner(&dir, "127.0.0.1:0", &args);
    let names = current_thread_rt().block_on(async {
        let channel = tonic::transport::Endpoint::from_shared(url.clone())
            .unwrap()
            .connect()
            .await
            .expect("connect");
        let mut client = ServerReflectionClient::new(channel);
        let request = ServerReflectionRequest {
            host: String::new(),
            message_request: Some(MessageRequest::ListServices(String::new())),
        };
        let mut replies = client
            .server_reflection_info(tokio_stream::iter(vec![request]))
            .await
            .unwrap()
            .into_inner();
        let reply = replies.message().await.unwrap().expect("one reply");
        match reply.message_response {
            Some(MessageResponse::ListServicesResponse(list)) => {
                list.service.into_iter().map(|s| s.name).collect::<Vec<_>>()
            }
            other => panic!("unexpected reflection reply {other:?}"),
        }
    });
    for want in ["soap.v1.Learner", "grpc.health.v1.Health"] {
        assert!(names.iter().any(|n| n == want), "{want} not in {names:?}");
    }
    assert_eq!(learner.stop(), Some(0));
}

/// A learner with a certificate; an actor and the status CLI verify it with the CA, a client
/// without TLS cannot talk to it.
#[test]
fn tls_learner_trains_with_a_verifying_actor() {
    let dir = scratch_dir("tls");
    let cert = rcgen::generate_simple_self_signed(vec!["localhost".to_string()]).expect("self-signed cert");
    let (cert_pem, key_pem) = (dir.join("cert.pem"), dir.join("key.pem"));
    std::fs::write(&cert_pem, cert.cert.pem()).unwrap();
    std::fs::write(&key_pem, cert.key_pair.serialize_pem()).unwrap();
    let run = dir.join("run");
    std::fs::create_dir_all(&run).unwrap();
    let args = corridor_l3_soap(&[
        "--total-steps",
        "4000",
        "--no-shm",
        "--tls-cert",
        cert_pem.to_str().unwrap(),
        "--tls-key",
        key_pem.to_str().unwrap(),
    ]);
    let (mut learner, url) = start_learner(&run, "127.0.0.1:0", &args);
    let https = url.replace("http://127.0.0.1", "https://localhost");
    let plain = std::process::Command::new(bin("learner"))
        .args(["status", "--connect", &url])
        .output()
        .unwrap();
    assert!(
        !plain.status.success(),
        "plaintext status against a TLS learner must fail"
    );
    let status = std::process::Command::new(bin("learner"))
        .args([
            "status",
            "--connect",
            &https,
            "--json",
            "--tls-ca",
            cert_pem.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "status over TLS: {}",
        String::from_utf8_lossy(&status.stderr)
    );
    let _actor = start_actor(&https, &["--envs", "1", "--tls-ca", cert_pem.to_str().unwrap()]);
    wait_finished(&mut learner, Duration::from_secs(120), &run);
    assert!(summary(&run)["env_steps"].as_u64().unwrap() >= 4000);

    // `--local-actors` with TLS: the spawned actors connect over https and verify the same
    // certificate (they used to dial plain HTTP and never connect).
    let local = dir.join("local");
    let mut args = args.clone();
    args.extend(["--local-actors", "1"]);
    let (mut learner, _) = start_learner(&local, "127.0.0.1:0", &args);
    wait_finished(&mut learner, Duration::from_secs(120), &local);
    assert!(summary(&local)["env_steps"].as_u64().unwrap() >= 4000);
}
