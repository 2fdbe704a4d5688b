//! The gRPC server: the `soap.v1.Learner` service with health (SERVING while training) and
//! reflection on one port, until the run stops it.
use super::service::LearnerService;
use super::{ServeOptions, Shared};
use anyhow::{Context, Result};
use soap_proto::learner_server::LearnerServer;
use std::sync::Arc;

/// gRPC: the learner service, health (SERVING while training) and reflection.
pub async fn run_server(
    shared: Arc<Shared>,
    listener: tokio::net::TcpListener,
    opts: ServeOptions,
    stop: tokio_util::sync::CancellationToken,
) -> Result<()> {
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<LearnerServer<LearnerService>>().await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(soap_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .context("cannot build gRPC reflection")?;
    let service = LearnerServer::new(LearnerService::new(shared))
        .max_decoding_message_size(opts.max_chunk_bytes)
        .max_encoding_message_size(usize::MAX);
    let mut builder = tonic::transport::Server::builder();
    if let Some((cert, key)) = &opts.tls {
        let cert = std::fs::read(cert).with_context(|| format!("cannot read {}", cert.display()))?;
        let key = std::fs::read(key).with_context(|| format!("cannot read {}", key.display()))?;
        let tls = tonic::transport::ServerTlsConfig::new().identity(tonic::transport::Identity::from_pem(cert, key));
        builder = builder.tls_config(tls).context("invalid TLS configuration")?;
    }
    builder
        .add_service(health_service)
        .add_service(reflection)
        .add_service(service)
        // Small messages (weights of a small net, heartbeats) must not wait for Nagle's algorithm:
        // a sync run does one weights round trip per update.
        .serve_with_incoming_shutdown(
            tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true)),
            async {
                stop.cancelled().await;
            },
        )
        .await
        .context("gRPC server failed")
}
