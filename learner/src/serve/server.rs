//! The gRPC server: the `soap.v1.Learner` service with health (SERVING while training) and
//! reflection on one port, until the run cancels it.
//!
//! Limits against broken or hostile clients: the token is checked on the request headers
//! before any body is read ([`Guard`]); unary calls have a deadline; HTTP/2 and TCP keepalives
//! drop half-open connections; connections and concurrent calls per connection are capped.
use super::service::LearnerService;
use super::{ServeOptions, Shared};
use anyhow::{Context, Result};
use soap_proto::learner_server::LearnerServer;
use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context as TaskContext, Poll};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::TcpStream;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tokio_stream::StreamExt;
use tokio_util::sync::CancellationToken;
use tonic::body::Body;
use tonic::codegen::http;
use tonic::server::NamedService;
use tonic::transport::server::{Connected, TcpConnectInfo};

/// HTTP/2 ping interval: a peer that stops answering is noticed within interval + timeout.
const KEEPALIVE_INTERVAL: Duration = Duration::from_secs(10);
/// How long an HTTP/2 ping may go unanswered before the connection is closed.
const KEEPALIVE_TIMEOUT: Duration = Duration::from_secs(10);
/// TCP keepalive, for peers that vanish without closing (power loss, network partition).
const TCP_KEEPALIVE: Duration = Duration::from_secs(30);
/// Most connections open at once; more are closed on accept.
pub const MAX_CONNECTIONS: usize = 2048;
/// Most calls in flight on one connection (an actor needs three: chunks, weights, heartbeat).
pub const MAX_CALLS_PER_CONNECTION: usize = 256;
/// Deadline of a unary call, body included: a client that trickles its request is cut off.
pub const UNARY_TIMEOUT: Duration = Duration::from_secs(10);

/// gRPC: the learner service, health (SERVING while training) and reflection, until `stop` is
/// cancelled.
pub async fn run_server(
    shared: Arc<Shared>,
    listener: tokio::net::TcpListener,
    opts: ServeOptions,
    stop: CancellationToken,
) -> Result<()> {
    let (health, health_service) = tonic_health::server::health_reporter();
    health.set_serving::<LearnerServer<LearnerService>>().await;
    let reflection = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(soap_proto::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .context("cannot build gRPC reflection")?;
    let service = LearnerServer::new(LearnerService::new(Arc::clone(&shared)))
        .max_decoding_message_size(opts.max_chunk_bytes)
        .max_encoding_message_size(usize::MAX);
    let service = Guard {
        inner: service,
        shared,
        public_status: !opts.status_needs_token,
    };
    let mut builder = tonic::transport::Server::builder()
        .http2_keepalive_interval(Some(KEEPALIVE_INTERVAL))
        .http2_keepalive_timeout(Some(KEEPALIVE_TIMEOUT))
        .concurrency_limit_per_connection(MAX_CALLS_PER_CONNECTION)
        .max_concurrent_streams(Some(MAX_CALLS_PER_CONNECTION as u32));
    if let Some((cert, key)) = &opts.tls {
        let cert = std::fs::read(cert).with_context(|| format!("cannot read {}", cert.display()))?;
        let key = std::fs::read(key).with_context(|| format!("cannot read {}", key.display()))?;
        let tls = tonic::transport::ServerTlsConfig::new().identity(tonic::transport::Identity::from_pem(cert, key));
        builder = builder.tls_config(tls).context("invalid TLS configuration")?;
    }
    // Small messages (weights of a small net, heartbeats) must not wait for Nagle's algorithm:
    // a sync run does one weights round trip per update.
    let incoming = tonic::transport::server::TcpIncoming::from(listener)
        .with_nodelay(Some(true))
        .with_keepalive(Some(TCP_KEEPALIVE));
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    let incoming = incoming.filter_map(move |conn| match conn {
        Ok(io) => match Arc::clone(&slots).try_acquire_owned() {
            Ok(permit) => Some(Ok(Capped { io, _permit: permit })),
            Err(_) => {
                tracing::warn!("{MAX_CONNECTIONS} connections open: closing a new one");
                None
            }
        },
        Err(e) => Some(Err(e)),
    });
    builder
        .add_service(health_service)
        .add_service(reflection)
        .add_service(service)
        .serve_with_incoming_shutdown(incoming, stop.cancelled_owned())
        .await
        .context("gRPC server failed")
}

/// The learner service behind a gate: the run's token is checked on the headers, before the
/// request body is read or decoded (a 16 MiB chunk from a stranger costs nothing), and unary
/// calls get [`UNARY_TIMEOUT`].
#[derive(Clone)]
struct Guard<S> {
    inner: S,
    shared: Arc<Shared>,
    /// `Status` is answered without the token.
    public_status: bool,
}

impl<S: NamedService> NamedService for Guard<S> {
    const NAME: &'static str = S::NAME;
}

/// The unary methods (everything but the two streams).
fn is_unary(path: &str) -> bool {
    !(path.ends_with("/StreamTrajectories") || path.ends_with("/SubscribeWeights"))
}

impl<S> tonic::codegen::Service<http::Request<Body>> for Guard<S>
where
    S: tonic::codegen::Service<http::Request<Body>, Response = http::Response<Body>, Error = Infallible>
        + Send
        + 'static,
    S::Future: Send + 'static,
{
    type Response = http::Response<Body>;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<Self::Response, Infallible>> + Send>>;

    fn poll_ready(&mut self, cx: &mut TaskContext<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, request: http::Request<Body>) -> Self::Future {
        let path = request.uri().path().to_string();
        let exempt = self.public_status && path.ends_with("/Status");
        if !exempt && !authorized(&self.shared, request.headers()) {
            self.shared
                .registry
                .lock()
                .expect("registry lock")
                .counters
                .unauthenticated += 1;
            let status = tonic::Status::unauthenticated(
                "missing or wrong token: pass the run's token (--token-file or SOAP_TOKEN)",
            );
            return Box::pin(std::future::ready(Ok(status.into_http())));
        }
        let call = self.inner.call(request);
        if !is_unary(&path) {
            return Box::pin(call);
        }
        Box::pin(async move {
            match tokio::time::timeout(UNARY_TIMEOUT, call).await {
                Ok(response) => response,
                Err(_) => Ok(
                    tonic::Status::deadline_exceeded(format!("{path} took longer than {UNARY_TIMEOUT:?}")).into_http(),
                ),
            }
        })
    }
}

/// Whether the headers carry `authorization: Bearer TOKEN` (always, when the run has none).
fn authorized(shared: &Shared, headers: &http::HeaderMap) -> bool {
    let Some(token) = &shared.token else { return true };
    let given = headers.get("authorization").map(|v| v.as_bytes()).unwrap_or(b"");
    let expected = format!("Bearer {token}");
    super::registry::constant_time_eq(given, expected.as_bytes())
}

/// An accepted connection holding one of the [`MAX_CONNECTIONS`] permits until it closes.
struct Capped {
    io: TcpStream,
    _permit: OwnedSemaphorePermit,
}

impl Connected for Capped {
    type ConnectInfo = TcpConnectInfo;

    fn connect_info(&self) -> TcpConnectInfo {
        self.io.connect_info()
    }
}

impl AsyncRead for Capped {
    fn poll_read(self: Pin<&mut Self>, cx: &mut TaskContext<'_>, buf: &mut ReadBuf<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().io).poll_read(cx, buf)
    }
}

impl AsyncWrite for Capped {
    fn poll_write(self: Pin<&mut Self>, cx: &mut TaskContext<'_>, buf: &[u8]) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.get_mut().io).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut TaskContext<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().io).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut TaskContext<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.get_mut().io).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut TaskContext<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        Pin::new(&mut self.get_mut().io).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.io.is_write_vectored()
    }
}
