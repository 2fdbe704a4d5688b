//! The gRPC server: the `soap.v1.Learner` service with health (SERVING while training) and
//! reflection on one port, until the run cancels it.
//!
//! Limits against broken or hostile clients: the token is checked on the request headers
//! before any body is read ([`Guard`]); unary calls have a deadline; HTTP/2 and TCP keepalives
//! drop half-open connections; connections and concurrent calls per connection are capped, and
//! a connection that sends nothing (no HTTP/2 preface, no TLS ClientHello) within
//! [`FIRST_BYTES_TIMEOUT`] is closed, and one that has made no request with the run's token
//! within [`UNAUTHENTICATED_TIMEOUT`] (a stalled TLS handshake, an idle HTTP/2 session) is
//! closed too, so strangers cannot hold the slots actors need.
use super::service::LearnerService;
use super::{ServeOptions, Shared};
use anyhow::{Context, Result};
use soap_proto::learner_server::LearnerServer;
use std::convert::Infallible;
use std::future::Future;
use std::pin::Pin;
use std::sync::atomic::{AtomicBool, Ordering};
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
/// How long a new connection may stay silent: every real client writes its HTTP/2 preface or
/// TLS ClientHello at once.
pub const FIRST_BYTES_TIMEOUT: Duration = Duration::from_secs(2);
/// How long a connection may stay open without one request that carries the run's token (any
/// request, when the run has none): a TLS handshake that stalls, a session that only answers
/// pings or only asks `Status` is closed then. Actors register at once.
pub const UNAUTHENTICATED_TIMEOUT: Duration = Duration::from_secs(10);
/// How long a TLS handshake may take.
const TLS_HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(5);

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
        let tls = tonic::transport::ServerTlsConfig::new()
            .identity(tonic::transport::Identity::from_pem(cert, key))
            .timeout(TLS_HANDSHAKE_TIMEOUT);
        builder = builder.tls_config(tls).context("invalid TLS configuration")?;
    }
    // Small messages (weights of a small net, heartbeats) must not wait for Nagle's algorithm:
    // a sync run does one weights round trip per update.
    let incoming = tonic::transport::server::TcpIncoming::from(listener)
        .with_nodelay(Some(true))
        .with_keepalive(Some(TCP_KEEPALIVE));
    raise_open_files_limit(MAX_CONNECTIONS as u64 + 256);
    let slots = Arc::new(Semaphore::new(MAX_CONNECTIONS));
    let incoming = incoming.filter_map(move |conn| match conn {
        Ok(io) => match Arc::clone(&slots).try_acquire_owned() {
            Ok(permit) => Some(Ok(Capped {
                io,
                _permit: permit,
                silent_until: Some(Box::pin(tokio::time::sleep(FIRST_BYTES_TIMEOUT))),
                authenticated: Arc::new(AtomicBool::new(false)),
                unauthenticated_until: Some(Box::pin(tokio::time::sleep(UNAUTHENTICATED_TIMEOUT))),
            })),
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
        let authorized = authorized(&self.shared, request.headers());
        if authorized {
            // The connection has shown the token: it may stay open (with TLS, tonic inserts
            // the inner connection's info as well).
            if let Some(info) = request.extensions().get::<CappedInfo>() {
                info.authenticated.store(true, Ordering::Relaxed);
            }
        }
        if !exempt && !authorized {
            self.shared.counters.unauthenticated.incr();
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
/// Raises this process's soft limit of open files towards `want` (within the hard limit), so
/// [`MAX_CONNECTIONS`] sockets fit where the default soft limit is 1024.
fn raise_open_files_limit(want: u64) {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit write and read the one struct passed.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut lim) == 0 && lim.rlim_cur < want {
            lim.rlim_cur = want.min(lim.rlim_max);
            libc::setrlimit(libc::RLIMIT_NOFILE, &lim);
        }
    }
}

fn authorized(shared: &Shared, headers: &http::HeaderMap) -> bool {
    let Some(token) = &shared.token else { return true };
    let given = headers.get("authorization").map(|v| v.as_bytes()).unwrap_or(b"");
    let expected = format!("Bearer {token}");
    super::registry::constant_time_eq(given, expected.as_bytes())
}

/// An accepted connection holding one of the [`MAX_CONNECTIONS`] permits until it closes,
/// failing its reads with `TimedOut` when its first bytes do not come within
/// [`FIRST_BYTES_TIMEOUT`] or no request with the token within [`UNAUTHENTICATED_TIMEOUT`].
struct Capped {
    io: TcpStream,
    _permit: OwnedSemaphorePermit,
    /// Armed until the first bytes arrive.
    silent_until: Option<Pin<Box<tokio::time::Sleep>>>,
    /// Set by [`Guard`] on the connection's first request with the token.
    authenticated: Arc<AtomicBool>,
    /// Armed until `authenticated` is seen set.
    unauthenticated_until: Option<Pin<Box<tokio::time::Sleep>>>,
}

/// What each request of a [`Capped`] connection carries in its extensions.
#[derive(Clone)]
struct CappedInfo {
    _tcp: TcpConnectInfo,
    authenticated: Arc<AtomicBool>,
}

impl Connected for Capped {
    type ConnectInfo = CappedInfo;

    fn connect_info(&self) -> CappedInfo {
        CappedInfo {
            _tcp: self.io.connect_info(),
            authenticated: Arc::clone(&self.authenticated),
        }
    }
}

/// A read error that makes the server close the connection.
fn timed_out(why: &str) -> Poll<std::io::Result<()>> {
    Poll::Ready(Err(std::io::Error::new(std::io::ErrorKind::TimedOut, why.to_string())))
}

impl AsyncRead for Capped {
    fn poll_read(self: Pin<&mut Self>, cx: &mut TaskContext<'_>, buf: &mut ReadBuf<'_>) -> Poll<std::io::Result<()>> {
        let me = self.get_mut();
        let before = buf.filled().len();
        let read = Pin::new(&mut me.io).poll_read(cx, buf);
        if me.unauthenticated_until.is_some() && me.authenticated.load(Ordering::Relaxed) {
            me.unauthenticated_until = None;
        }
        if me.silent_until.is_some() && matches!(read, Poll::Ready(_)) && buf.filled().len() > before {
            me.silent_until = None;
        }
        if !matches!(read, Poll::Pending) {
            return read;
        }
        // Waiting for the peer: the deadlines still armed wake this read when they pass.
        if let Some(Poll::Ready(())) = me.silent_until.as_mut().map(|s| s.as_mut().poll(cx)) {
            return timed_out("no bytes within the first-bytes deadline");
        }
        if let Some(Poll::Ready(())) = me.unauthenticated_until.as_mut().map(|s| s.as_mut().poll(cx)) {
            return timed_out("no request with the token within the deadline");
        }
        Poll::Pending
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
