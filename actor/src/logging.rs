//! The actor's log setup: `tracing` events to stderr, filtered by `RUST_LOG` (default `info`).
//! The actor draws no progress bar, so its lines go straight to stderr; colours only on a
//! terminal (a local actor's log file and containers stay plain text).
use std::io::IsTerminal;
use tracing_subscriber::EnvFilter;

/// Installs the stderr subscriber; called once, first thing in `main`.
pub fn init() {
    let stderr = std::io::stderr;
    tracing_subscriber::fmt()
        .with_writer(stderr)
        .with_ansi(stderr().is_terminal())
        .with_target(false)
        .with_env_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")))
        .init();
}
