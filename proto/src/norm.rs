//! [`soap_common::normalize::NormStats`] ↔ the `NormStats` message: normalisation moments as
//! actors report them and the learner broadcasts them. Protobuf doubles carry f64 exactly, so
//! a round trip is lossless.
use crate::{NormStats as WireNormStats, RunningMeanStd as WireRms};
use soap_common::normalize::{NormStats, RunningMeanStd};

/// Why a `NormStats` message is not a set of moments.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NormError {
    /// The `obs` or `ret` part is absent.
    #[error("normaliser {part} moments are missing")]
    Missing {
        /// `obs` or `ret`.
        part: &'static str,
    },
    /// `mean` and `var` differ in length.
    #[error("normaliser {part} has {mean} means but {var} variances")]
    Lengths {
        /// `obs` or `ret`.
        part: &'static str,
        /// Means sent.
        mean: usize,
        /// Variances sent.
        var: usize,
    },
}

/// The message for `stats`.
pub fn to_wire(stats: &NormStats) -> WireNormStats {
    let rms = |r: &RunningMeanStd| WireRms {
        count: r.count(),
        mean: r.mean().to_vec(),
        var: r.var().to_vec(),
    };
    WireNormStats {
        obs: Some(rms(&stats.obs)),
        ret: Some(rms(&stats.ret)),
    }
}

/// The moments a message carries (structure only; the chunk codec also bounds the values).
pub fn from_wire(msg: WireNormStats) -> Result<NormStats, NormError> {
    let rms = |part: &'static str, r: Option<WireRms>| {
        let r = r.ok_or(NormError::Missing { part })?;
        let (mean, var) = (r.mean.len(), r.var.len());
        RunningMeanStd::from_parts(r.mean, r.var, r.count).ok_or(NormError::Lengths { part, mean, var })
    };
    Ok(NormStats {
        obs: rms("obs", msg.obs)?,
        ret: rms("ret", msg.ret)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let mut s = NormStats::new(3);
        s.obs.update(&[0.1, 1.0 / 3.0, -7.25, 2.0, 1e-300, 5.5]);
        s.ret.update(&[std::f64::consts::PI, -0.3]);
        assert_eq!(from_wire(to_wire(&s)).unwrap(), s);
    }

    #[test]
    fn refuses_missing_parts_and_ragged_moments() {
        let mut msg = to_wire(&NormStats::new(2));
        msg.obs.as_mut().unwrap().var.pop();
        assert_eq!(
            from_wire(msg.clone()).unwrap_err(),
            NormError::Lengths {
                part: "obs",
                mean: 2,
                var: 1
            }
        );
        msg.ret = None;
        msg.obs = to_wire(&NormStats::new(2)).obs;
        assert_eq!(from_wire(msg).unwrap_err(), NormError::Missing { part: "ret" });
    }
}
