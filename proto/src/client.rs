//! Connecting to a learner: one channel, the shared token on every call, optional TLS, and
//! keepalives so a half-open connection (a learner that vanished or stopped answering) ends the
//! calls on it instead of hanging them. Used by the actor and by `learner status`, which also
//! read the token here (from a file or `SOAP_TOKEN`, so it never shows in `ps`).
use crate::learner_client::LearnerClient;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tonic::metadata::MetadataValue;
use tonic::service::interceptor::InterceptedService;
use tonic::service::Interceptor;
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tonic::{Request, Status};

/// A learner client whose calls carry the token.
pub type Client = LearnerClient<InterceptedService<Channel, TokenInterceptor>>;

/// Adds `authorization: Bearer TOKEN` to every call (nothing without a token).
#[derive(Clone, Debug)]
pub struct TokenInterceptor {
    header: Option<MetadataValue<tonic::metadata::Ascii>>,
}

impl Interceptor for TokenInterceptor {
    fn call(&mut self, mut request: Request<()>) -> Result<Request<()>, Status> {
        if let Some(h) = &self.header {
            request.metadata_mut().insert("authorization", h.clone());
        }
        Ok(request)
    }
}

/// Why a connection could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ConnectError {
    /// The URL or TLS settings are invalid.
    #[error("invalid learner address {url}: {source}")]
    Endpoint {
        /// What was given.
        url: String,
        /// tonic's reason.
        source: tonic::transport::Error,
    },
    /// The token has characters a header cannot carry.
    #[error("the token must be printable ASCII")]
    Token,
    /// The learner could not be reached.
    #[error("cannot reach the learner at {url}: {source}")]
    Unreachable {
        /// What was given.
        url: String,
        /// tonic's reason.
        source: tonic::transport::Error,
    },
}

/// How long a TCP connect (and the TLS handshake) may take.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(3);
/// HTTP/2 ping interval, also while no call is open.
pub const KEEPALIVE_INTERVAL: Duration = Duration::from_secs(5);
/// How long a ping may go unanswered before the connection (and every call on it) fails.
pub const KEEPALIVE_TIMEOUT: Duration = Duration::from_secs(5);
/// Deadline a client puts on each unary call (`grpc-timeout`).
pub const UNARY_TIMEOUT: Duration = Duration::from_secs(10);

/// Example tokens that appear in the repository's docs and deploy files: a learner refuses
/// them, since anyone who read the docs knows them.
pub const EXAMPLE_TOKENS: &[&str] = &["soaprl-change-me", "change-me", "changeme"];
/// Shortest token a learner accepts.
pub const MIN_TOKEN_CHARS: usize = 16;

/// Why no usable token could be had.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    /// The token file could not be read.
    #[error("cannot read the token file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The token file holds nothing.
    #[error("the token file {0} is empty")]
    Empty(PathBuf),
    /// Both a token file and a token (`--token` or `SOAP_TOKEN`) were given.
    #[error("give the token once: --token-file or SOAP_TOKEN (or --token), not both")]
    Twice,
    /// Shorter than [`MIN_TOKEN_CHARS`].
    #[error("the token has {0} characters; use at least {MIN_TOKEN_CHARS} (e.g. `openssl rand -hex 16`)")]
    TooShort(usize),
    /// One of [`EXAMPLE_TOKENS`].
    #[error("the token is an example from the docs; generate one (e.g. `openssl rand -hex 16`)")]
    Example,
}

/// The token from `--token-file PATH` (first line, surrounding whitespace removed) or from
/// `--token`/`SOAP_TOKEN` (`given`); `None` when neither is set.
pub fn read_token(given: Option<&str>, file: Option<&Path>) -> Result<Option<String>, TokenError> {
    match (given, file) {
        (Some(_), Some(_)) => Err(TokenError::Twice),
        (Some(t), None) => Ok(Some(t.to_string())),
        (None, None) => Ok(None),
        (None, Some(path)) => {
            let text = std::fs::read_to_string(path).map_err(|source| TokenError::Read {
                path: path.to_path_buf(),
                source,
            })?;
            let token = text.lines().next().unwrap_or("").trim();
            if token.is_empty() {
                return Err(TokenError::Empty(path.to_path_buf()));
            }
            Ok(Some(token.to_string()))
        }
    }
}

/// Refuses tokens a learner must not serve with: short ones and the docs' examples.
pub fn check_token_strength(token: &str) -> Result<(), TokenError> {
    if EXAMPLE_TOKENS.contains(&token) {
        return Err(TokenError::Example);
    }
    let n = token.chars().count();
    if n < MIN_TOKEN_CHARS {
        return Err(TokenError::TooShort(n));
    }
    Ok(())
}

/// Whether a token sent to `url` travels in clear beyond this machine: plain `http://` to a
/// host that is not a loopback address (`127.0.0.0/8`, `::1`, `localhost`).
pub fn token_in_clear(url: &str) -> bool {
    let Ok(uri) = url.parse::<tonic::codegen::http::Uri>() else {
        return false;
    };
    uri.scheme_str() == Some("http") && !uri.host().is_some_and(is_loopback_host)
}

/// Whether a URL host (a name, an IPv4 address or a bracketed IPv6 one) is this machine's:
/// `localhost` or a loopback address.
pub fn is_loopback_host(host: &str) -> bool {
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host.eq_ignore_ascii_case("localhost") || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

/// `message` as a request with the client's unary deadline.
pub fn unary<T>(message: T) -> Request<T> {
    let mut r = Request::new(message);
    r.set_timeout(UNARY_TIMEOUT);
    r
}

/// Connects to `url` (`http://` or, with `tls_ca`, `https://`), with a decoding limit of
/// `max_message_bytes` for weights. The channel pings the learner every
/// [`KEEPALIVE_INTERVAL`], so calls on a dead or frozen connection fail after at most
/// [`KEEPALIVE_INTERVAL`] + [`KEEPALIVE_TIMEOUT`].
pub async fn connect(
    url: &str,
    token: Option<&str>,
    tls_ca: Option<&[u8]>,
    max_message_bytes: usize,
) -> Result<Client, ConnectError> {
    let endpoint_err = |source| ConnectError::Endpoint {
        url: url.to_string(),
        source,
    };
    let mut endpoint = Endpoint::from_shared(url.to_string())
        .map_err(endpoint_err)?
        .connect_timeout(CONNECT_TIMEOUT)
        .http2_keep_alive_interval(KEEPALIVE_INTERVAL)
        .keep_alive_timeout(KEEPALIVE_TIMEOUT)
        .keep_alive_while_idle(true)
        .tcp_keepalive(Some(Duration::from_secs(30)))
        .tcp_nodelay(true);
    if let Some(ca) = tls_ca {
        let tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca));
        endpoint = endpoint.tls_config(tls).map_err(endpoint_err)?;
    }
    let channel = endpoint.connect().await.map_err(|source| ConnectError::Unreachable {
        url: url.to_string(),
        source,
    })?;
    if token.is_some() && token_in_clear(url) {
        static SAID: std::sync::Once = std::sync::Once::new();
        SAID.call_once(|| {
            tracing::warn!(
                "{url}: the run's token goes in clear over the network (http://); use https:// with --tls-ca \
                 unless the network is private"
            );
        });
    }
    let header = match token {
        Some(t) => Some(format!("Bearer {t}").parse().map_err(|_| ConnectError::Token)?),
        None => None,
    };
    Ok(LearnerClient::with_interceptor(channel, TokenInterceptor { header })
        .max_decoding_message_size(max_message_bytes)
        .max_encoding_message_size(max_message_bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_token_goes_in_clear_only_over_http_beyond_loopback() {
        for url in ["http://10.0.0.5:50051", "http://learner:50051", "http://[fd00::1]:1"] {
            assert!(token_in_clear(url), "{url}");
        }
        for url in [
            "http://127.0.0.1:50051",
            "http://127.9.9.9:1",
            "http://[::1]:50051",
            "http://localhost:50051",
            "https://10.0.0.5:50051",
        ] {
            assert!(!token_in_clear(url), "{url}");
        }
    }

    #[test]
    fn weak_and_example_tokens_are_refused() {
        assert!(matches!(check_token_strength("short"), Err(TokenError::TooShort(5))));
        assert!(matches!(
            check_token_strength("soaprl-change-me"),
            Err(TokenError::Example)
        ));
        assert!(check_token_strength("0123456789abcdef").is_ok());
    }

    #[test]
    fn the_token_file_wins_only_alone() {
        let path = std::env::temp_dir().join(format!("soap-token-test-{}", std::process::id()));
        std::fs::write(&path, "  0123456789abcdef\n").unwrap();
        assert_eq!(
            read_token(None, Some(&path)).unwrap().as_deref(),
            Some("0123456789abcdef")
        );
        assert!(matches!(read_token(Some("x"), Some(&path)), Err(TokenError::Twice)));
        std::fs::write(&path, "\n").unwrap();
        assert!(matches!(read_token(None, Some(&path)), Err(TokenError::Empty(_))));
        std::fs::remove_file(&path).unwrap();
        assert_eq!(read_token(Some("t"), None).unwrap().as_deref(), Some("t"));
    }
}
