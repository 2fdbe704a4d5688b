//! [`Failure`]: why a session with the learner ended before training did, and whether
//! reconnecting can help.
use crate::heartbeat::Heartbeat;
use anyhow::anyhow;

/// Why a session ended before the learner finished training (`Ok(())` means it did).
pub(crate) enum Failure {
    /// Retrying cannot help (wrong token, wrong env, more envs than the run has).
    Fatal(anyhow::Error),
    /// The learner went away or refused for now; `progressed` if chunks were accepted.
    Retry { error: anyhow::Error, progressed: bool },
}

/// A failure worth retrying, without progress.
pub(crate) fn retry(error: impl Into<anyhow::Error>) -> Failure {
    Failure::Retry {
        error: error.into(),
        progressed: false,
    }
}

/// A failure retrying cannot cure.
pub(crate) fn fatal(error: impl Into<anyhow::Error>) -> Failure {
    Failure::Fatal(error.into())
}

/// A gRPC refusal: authentication, argument and range errors are final (the learner said
/// retrying the same request cannot succeed), the rest are retried.
pub(crate) fn classify(context: &str, s: tonic::Status) -> Failure {
    use tonic::Code;
    let error = anyhow!("{context}: {} ({:?})", s.message(), s.code());
    match s.code() {
        Code::Unauthenticated | Code::InvalidArgument | Code::PermissionDenied | Code::OutOfRange => {
            Failure::Fatal(error)
        }
        _ => retry(error),
    }
}

/// A failed link: final when the learner refused for good ([`crate::link::Refused`]), else
/// retried, `progressed` when the learner accepted chunks of this session (sent chunks it
/// refused are no progress, so `--give-up-after` still runs).
pub(crate) fn lost(error: anyhow::Error, beat: &Heartbeat) -> Failure {
    if error.downcast_ref::<crate::link::Refused>().is_some() {
        return Failure::Fatal(error);
    }
    Failure::Retry {
        error,
        progressed: beat.accepted() > 0,
    }
}
