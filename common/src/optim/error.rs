//! Errors of the optimiser and of gradient clipping.
//!
//! A checkpoint may come from another model, and a candle call may fail on a bad gradient
//! shape; both are reported instead of panicking so the learner can refuse to resume cleanly.

use thiserror::Error;

/// What can go wrong while stepping or restoring an optimiser.
#[derive(Debug, Error)]
pub enum OptimError {
    /// A restored [`super::AdamState`] does not fit the parameters (names or sizes differ).
    #[error("optimiser state does not match the parameters: {0}")]
    StateMismatch(String),
    /// Parameter values given (a checkpoint, a gradient) do not fit the model's parameters.
    #[error("parameters do not match the model: {0}")]
    ParamsMismatch(String),
    /// The [`candle_nn::VarMap`] lock was poisoned by a panic elsewhere.
    #[error("the VarMap mutex is poisoned")]
    Poisoned,
    /// A candle operation failed (dtype conversion, shape of a gradient, setting a variable).
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_problem() {
        let e = OptimError::StateMismatch("no m for \"w\"".into());
        assert_eq!(
            e.to_string(),
            "optimiser state does not match the parameters: no m for \"w\""
        );
        let c: OptimError = candle_core::Error::Msg("boom".into()).into();
        assert!(c.to_string().contains("boom"));
    }
}
