//! The `soap.v1` wire contract (`proto/soap.proto`): generated types and stubs, plus the
//! conversions both ends share, so a chunk, a config or a set of normalisation moments means
//! the same on either side of either transport.
//!
//! # Layout
//! - [`chunk`]: a rollout ↔ a `TrajectoryChunk`; decoding is validation ([`chunk::ChunkError`]).
//! - [`config`]: the run's `TrainConfig` as a typed message, both ways.
//! - [`norm`]: the normaliser's moments as `NormStats`.
//! - [`weights`]: parameters ↔ the safetensors bytes of a `Weights` message.
//! - [`client`]: the gRPC client connection: token, TLS, keepalives.
//! - [`shm`]: the iceoryx2 shared-memory data plane, both ends (learner and actor).

mod generated {
    #![allow(missing_docs, clippy::all)]
    tonic::include_proto!("soap.v1");
}
pub mod chunk;
pub mod client;
pub mod config;
pub mod norm;
pub mod shm;
pub mod weights;

pub use generated::*;

/// The message of the `FAILED_PRECONDITION` a finished run answers `Register` with: an actor
/// that reads it has nothing left to do and exits 0.
pub const TRAINING_OVER: &str = "training is over";

/// The encoded descriptor set, served by gRPC reflection so `grpcurl` needs no proto file.
pub const FILE_DESCRIPTOR_SET: &[u8] = tonic::include_file_descriptor_set!("soap_descriptor");
