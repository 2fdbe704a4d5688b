//! Shutdown on SIGINT/SIGTERM: a signal cancels the run's [`CancellationToken`]; the training
//! loop and every source wait on it, stop at the next rollout boundary, write a final
//! checkpoint and let their actors go.
use tokio_util::sync::CancellationToken;

/// Cancels `token` at the first SIGINT or SIGTERM (or returns when `token` is cancelled for
/// another reason, so the task never outlives the run).
pub async fn watch_signals(token: CancellationToken) {
    use tokio::signal::unix::{signal, SignalKind};
    let (Ok(mut term), Ok(mut int)) = (signal(SignalKind::terminate()), signal(SignalKind::interrupt())) else {
        tracing::warn!("cannot install signal handlers: SIGINT/SIGTERM will not checkpoint");
        return;
    };
    tokio::select! {
        _ = term.recv() => tracing::info!("SIGTERM received, stopping with a final checkpoint"),
        _ = int.recv() => tracing::info!("SIGINT received, stopping with a final checkpoint"),
        _ = token.cancelled() => return,
    }
    token.cancel();
}
