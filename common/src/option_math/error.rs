//! Errors of the option math: the only thing that can be wrong with its input is its shape.
//!
//! For T steps and n options the expected lengths are T (reward, done), T×n (zeta, log_pi,
//! value, value_next) and T×n×n (psi); see [`super::StreamInputs`].

/// Why a [`super::StreamInputs`] cannot be fed to the backward pass.
///
/// Returned by [`super::StreamInputs::validate`] so the learner can reject a malformed
/// trajectory (with a gRPC `InvalidArgument`) instead of indexing out of bounds.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OptionMathError {
    /// `n = 0`: there is no option distribution to propagate.
    #[error("the number of options n must be at least 1")]
    NoOptions,
    /// A slice does not have the length implied by T (the length of `reward`) and n.
    #[error("`{field}` has length {actual}, expected {expected} (shape {shape})")]
    ShapeMismatch {
        /// The [`super::StreamInputs`] field (or function argument) with the wrong length.
        field: &'static str,
        /// The length implied by T and n.
        expected: usize,
        /// The length that was given.
        actual: usize,
        /// The logical shape, e.g. `"T×n×n"`, to make the message self-explaining.
        shape: &'static str,
    },
}

impl OptionMathError {
    /// Checks one length; the building block of every shape check in this module.
    pub(crate) fn check(field: &'static str, shape: &'static str, expected: usize, actual: usize) -> Result<(), Self> {
        if expected == actual {
            Ok(())
        } else {
            Err(Self::ShapeMismatch {
                field,
                expected,
                actual,
                shape,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mismatch_message_names_field_and_lengths() {
        let err = OptionMathError::check("psi", "T×n×n", 32, 31).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("psi") && msg.contains("31") && msg.contains("32"), "{msg}");
        assert!(OptionMathError::check("psi", "T×n×n", 32, 32).is_ok());
    }
}
