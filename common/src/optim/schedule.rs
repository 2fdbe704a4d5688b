//! Hyperparameter schedules in rl-zoo notation: `value(progress_remaining)` with
//! `progress_remaining = 1 − step / total_steps` going from 1 to 0 over training.
//!
//! - `"3e-4"` or `"const_3e-4"`: constant, `value(p) = 3e−4`;
//! - `"lin_3e-4"`: linear decay to 0, `value(p) = p · 3e−4`.
//!
//! A schedule prints and serialises as the string it parses from (constants print as a plain
//! number), and deserialises from either such a string or a bare number.

use std::fmt;
use std::str::FromStr;

use serde::de::{self, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use thiserror::Error;

/// A value that may change over training (learning rate, clip range, ...).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Schedule {
    /// The same value throughout.
    Constant(f64),
    /// Linear from the initial value at the start to 0 at the end (rl-zoo `lin_`).
    Linear(f64),
}

/// A schedule string that does not parse.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum ScheduleError {
    /// The number part is not a number.
    #[error("bad schedule {input:?}: expected \"<number>\", \"const_<number>\" or \"lin_<number>\"")]
    Syntax {
        /// The rejected input.
        input: String,
    },
    /// The number is negative, infinite or NaN.
    #[error("bad schedule {input:?}: the value must be finite and non-negative")]
    Value {
        /// The rejected input.
        input: String,
    },
}

impl Schedule {
    /// The value at `progress_remaining` (1 at the start of training, 0 at the end; clamped).
    pub fn value(&self, progress_remaining: f64) -> f64 {
        match *self {
            Schedule::Constant(v) => v,
            Schedule::Linear(v) => progress_remaining.clamp(0.0, 1.0) * v,
        }
    }

    /// The value at the start of training.
    pub fn initial(&self) -> f64 {
        self.value(1.0)
    }
}

impl FromStr for Schedule {
    type Err = ScheduleError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let trimmed = s.trim();
        let (make, number): (fn(f64) -> Schedule, &str) = if let Some(rest) = trimmed.strip_prefix("lin_") {
            (Schedule::Linear, rest)
        } else if let Some(rest) = trimmed.strip_prefix("const_") {
            (Schedule::Constant, rest)
        } else {
            (Schedule::Constant, trimmed)
        };
        let value: f64 = number
            .parse()
            .map_err(|_| ScheduleError::Syntax { input: s.to_string() })?;
        if !value.is_finite() || value < 0.0 {
            return Err(ScheduleError::Value { input: s.to_string() });
        }
        Ok(make(value))
    }
}

impl fmt::Display for Schedule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Schedule::Constant(v) => write!(f, "{v}"),
            Schedule::Linear(v) => write!(f, "lin_{v}"),
        }
    }
}

impl Serialize for Schedule {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Schedule {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        deserializer.deserialize_any(ScheduleVisitor)
    }
}

/// Accepts `"lin_3e-4"`-style strings and bare numbers.
struct ScheduleVisitor;

impl Visitor<'_> for ScheduleVisitor {
    type Value = Schedule;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a number or a schedule string like \"lin_3e-4\"")
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<Schedule, E> {
        v.parse().map_err(E::custom)
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<Schedule, E> {
        self.visit_str(&v.to_string())
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<Schedule, E> {
        self.visit_str(&v.to_string())
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<Schedule, E> {
        self.visit_str(&v.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_rl_zoo_notation() {
        assert_eq!("3e-4".parse::<Schedule>(), Ok(Schedule::Constant(3e-4)));
        assert_eq!("const_0.2".parse::<Schedule>(), Ok(Schedule::Constant(0.2)));
        assert_eq!("lin_2.5e-4".parse::<Schedule>(), Ok(Schedule::Linear(2.5e-4)));
        assert_eq!(" 1 ".parse::<Schedule>(), Ok(Schedule::Constant(1.0)));
    }

    #[test]
    fn linear_decays_to_zero() {
        let s: Schedule = "lin_3e-4".parse().unwrap();
        assert_eq!(s.value(1.0), 3e-4);
        assert!((s.value(0.25) - 7.5e-5).abs() < 1e-18);
        assert_eq!(s.value(0.0), 0.0);
        assert_eq!(s.value(-0.5), 0.0);
        assert_eq!(Schedule::Constant(0.2).value(0.1), 0.2);
    }

    #[test]
    fn bad_strings_are_errors() {
        for bad in ["", "lin_", "linear_3e-4", "3e-4x", "lin_abc", "const_"] {
            assert!(
                matches!(bad.parse::<Schedule>(), Err(ScheduleError::Syntax { .. })),
                "{bad:?}"
            );
        }
        for bad in ["-1", "lin_inf", "NaN", "lin_-3e-4"] {
            assert!(
                matches!(bad.parse::<Schedule>(), Err(ScheduleError::Value { .. })),
                "{bad:?}"
            );
        }
        let msg = "lin_x".parse::<Schedule>().unwrap_err().to_string();
        assert!(msg.contains("lin_x") && msg.contains("lin_<number>"), "{msg}");
    }

    #[test]
    fn display_and_serde_round_trip() {
        for s in [
            Schedule::Constant(3e-4),
            Schedule::Linear(2.5e-4),
            Schedule::Constant(0.2),
        ] {
            assert_eq!(s.to_string().parse::<Schedule>(), Ok(s));
            let json = serde_json::to_string(&s).unwrap();
            assert_eq!(serde_json::from_str::<Schedule>(&json).unwrap(), s);
        }
        assert_eq!(Schedule::Linear(0.001).to_string(), "lin_0.001");
        assert_eq!(
            serde_json::from_str::<Schedule>("0.0003").unwrap(),
            Schedule::Constant(3e-4)
        );
        assert_eq!(
            serde_yaml::from_str::<Schedule>("lin_0.2").unwrap(),
            Schedule::Linear(0.2)
        );
        assert_eq!(
            toml::from_str::<std::collections::HashMap<String, Schedule>>("lr = 1").unwrap()["lr"],
            Schedule::Constant(1.0)
        );
        assert!(serde_json::from_str::<Schedule>("\"lin_q\"").is_err());
    }
}
