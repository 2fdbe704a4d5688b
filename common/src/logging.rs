//! Log setup shared by the binaries: `tracing` events to stderr, filtered by `RUST_LOG`
//! (default `info`), so operators choose verbosity per module (`RUST_LOG=soap_learner=debug`).
use tracing_subscriber::EnvFilter;

/// Installs the stderr subscriber once; later calls (tests, a second binary entry) are no-ops.
pub fn init() {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}
