//! Connecting to a learner: one channel, the shared token on every call, optional TLS. Used by
//! the actor and by `learner status`.
use crate::learner_client::LearnerClient;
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

/// Connects to `url` (`http://` or, with `tls_ca`, `https://`), with a decoding limit of
/// `max_message_bytes` for weights.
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
        .connect_timeout(std::time::Duration::from_secs(3))
        .tcp_nodelay(true);
    if let Some(ca) = tls_ca {
        let tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(ca));
        endpoint = endpoint.tls_config(tls).map_err(endpoint_err)?;
    }
    let channel = endpoint.connect().await.map_err(|source| ConnectError::Unreachable {
        url: url.to_string(),
        source,
    })?;
    let header = match token {
        Some(t) => Some(format!("Bearer {t}").parse().map_err(|_| ConnectError::Token)?),
        None => None,
    };
    Ok(LearnerClient::with_interceptor(channel, TokenInterceptor { header })
        .max_decoding_message_size(max_message_bytes)
        .max_encoding_message_size(max_message_bytes))
}
