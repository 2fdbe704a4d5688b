//! Where the learner's candle model lives: the CPU (every build) or a CUDA GPU (a build with
//! `--features cuda`; ARCHITECTURE.md, "CUDA").
//!
//! Only the candle backend can train off the CPU; the fast backend is CPU code by design
//! (common/src/fast). Actor processes act on the CPU: a batch of 8 observations is too small
//! for a GPU to pay for its transfers. In-process acting runs a NatureCNN on the model's device,
//! where its weights are.
use candle_core::Device;
use std::fmt;
use std::str::FromStr;

/// A device as named on the command line: `cpu`, `cuda` (GPU 0) or `cuda:N`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DeviceChoice {
    /// The host (default).
    #[default]
    Cpu,
    /// CUDA device by ordinal.
    Cuda(usize),
}

/// A device that cannot be named or opened.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum DeviceError {
    /// Not `cpu`, `cuda` or `cuda:N`.
    #[error("unknown device {0:?}: expected cpu, cuda or cuda:N")]
    Unknown(String),
    /// The binary was built without candle's CUDA backend.
    #[error(
        "this build has no CUDA backend: rebuild with `cargo build --release -p soap-learner --features cuda` \
         (needs the CUDA toolkit's nvcc; `make check-cuda`), or train with --device cpu"
    )]
    NotCompiled,
    /// The CUDA driver refused (no GPU, no driver, ordinal out of range).
    #[error("cannot open CUDA device {ordinal}: {reason}")]
    Open {
        /// The requested ordinal.
        ordinal: usize,
        /// The driver's message.
        reason: String,
    },
}

impl FromStr for DeviceChoice {
    type Err = DeviceError;

    fn from_str(s: &str) -> Result<Self, DeviceError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "cpu" => Ok(Self::Cpu),
            "cuda" | "gpu" => Ok(Self::Cuda(0)),
            other => other
                .strip_prefix("cuda:")
                .and_then(|n| n.parse().ok())
                .map(Self::Cuda)
                .ok_or_else(|| DeviceError::Unknown(s.to_string())),
        }
    }
}

impl fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Cpu => f.write_str("cpu"),
            Self::Cuda(n) => write!(f, "cuda:{n}"),
        }
    }
}

impl DeviceChoice {
    /// Whether this is the host.
    pub fn is_cpu(self) -> bool {
        self == Self::Cpu
    }

    /// Opens the device: a CUDA choice fails with [`DeviceError::NotCompiled`] in a build
    /// without the `cuda` feature, and with the driver's reason where there is no such GPU.
    pub fn open(self) -> Result<Device, DeviceError> {
        match self {
            Self::Cpu => Ok(Device::Cpu),
            Self::Cuda(_) if !cfg!(feature = "cuda") => Err(DeviceError::NotCompiled),
            Self::Cuda(ordinal) => Device::new_cuda(ordinal).map_err(|e| DeviceError::Open {
                ordinal,
                reason: without_backtrace(e),
            }),
        }
    }
}

/// The driver's message alone: candle appends a captured backtrace when RUST_BACKTRACE is set,
/// which would bury the one line a user needs.
fn without_backtrace(e: candle_core::Error) -> String {
    match e {
        candle_core::Error::WithBacktrace { inner, .. } => inner.to_string(),
        e => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for (s, d) in [
            ("cpu", DeviceChoice::Cpu),
            ("CPU", DeviceChoice::Cpu),
            ("cuda", DeviceChoice::Cuda(0)),
            ("cuda:3", DeviceChoice::Cuda(3)),
        ] {
            assert_eq!(s.parse::<DeviceChoice>(), Ok(d));
            assert_eq!(d.to_string().parse::<DeviceChoice>(), Ok(d));
        }
        for bad in ["", "tpu", "cuda:", "cuda:x", "cuda:-1", "metal"] {
            assert_eq!(bad.parse::<DeviceChoice>(), Err(DeviceError::Unknown(bad.into())));
        }
    }

    #[test]
    fn cpu_opens() {
        assert!(DeviceChoice::Cpu.open().unwrap().is_cpu());
    }

    /// Without the feature, asking for a GPU names the rebuild instead of a driver error.
    #[cfg(not(feature = "cuda"))]
    #[test]
    fn cuda_without_the_feature_says_how_to_get_it() {
        let e = DeviceChoice::Cuda(0).open().unwrap_err();
        assert_eq!(e, DeviceError::NotCompiled);
        assert!(e.to_string().contains("--features cuda"), "{e}");
    }
}
