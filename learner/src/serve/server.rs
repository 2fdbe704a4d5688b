//! The gRPC server: the `soap.v1.Learner` service with health (SERVING while training) and
//! reflection on one port, and the signal watcher that turns SIGINT/SIGTERM into a shutdown.
use super::service::LearnerService;
use super::{ServeOptions, Shared};
use anyhow::{Context, Result};
use soap_proto::learner_server::LearnerServer;
use std::sync::atomic::Ordering;
use std::sync::Arc;

/// gRPC: the learner service, health (SERVING while training) and reflection.
pub async fn run_server(
    shared: Arc<Shared>,
    listener: tokio::net::TcpListener,
    opts: ServeOptions,
    stop: tokio::sync::oneshot::Receiver<()>,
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
                let _ = stop.await;
            },
        )
        .await
        .context("gRPC server failed")
}

/// SIGINT/SIGTERM: stop training, checkpoint, let actors go (DESIGN §9).
pub async fn watch_signals(shared: Arc<Shared>) {
    use tokio::signal::unix::{signal, SignalKind};
    let (Ok(mut term), Ok(mut int)) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) else {
        return;
    };
    tokio::select! {
        _ = term.recv() => {}
        _ = int.recv() => {}
    }
    eprintln!("learner: signal received, writing a final checkpoint");
    shared.shutdown.store(true, Ordering::SeqCst);
}
