//! Observation and action spaces, gymnasium style: `Discrete(k)` is `{0, .., k−1}`,
//! `Box { low, high }` is the axis-aligned set `low[i] ≤ x[i] ≤ high[i]` (bounds may be ±∞).
//!
//! Two widths matter downstream:
//! - `raw_dim`: f32s one value occupies in a flat trajectory buffer (a discrete value is stored
//!   as its index cast to f32, so `raw_dim(Discrete(k)) = 1`);
//! - `feature_dim`: the width of the network input after flattening, where a discrete value is
//!   one-hot encoded (`feature_dim(Discrete(k)) = k`), as in SB3's `preprocess_obs`.
//!
//! Box bounds are serialised through [`bounds_serde`] so that gymnasium's infinite bounds
//! (CartPole's velocities) survive formats without a literal for infinity, such as JSON.
use serde::{Deserialize, Serialize};

/// Observation / action spaces; the vocabulary every env, model and trajectory shares.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Space {
    /// `{0, .., n−1}`: one of `n` choices.
    Discrete(usize),
    /// A real vector bounded per component; `low.len() == high.len()` is the dimension.
    Box {
        /// Lower bound per component (may be −∞).
        #[serde(with = "bounds_serde")]
        low: Vec<f32>,
        /// Upper bound per component (may be +∞).
        #[serde(with = "bounds_serde")]
        high: Vec<f32>,
    },
}

impl Space {
    /// Number of f32s one raw value occupies in a flat buffer: Discrete -> 1 (the index as f32),
    /// Box -> low.len(). Sizes every observation/action buffer in the env and trajectory code.
    pub fn raw_dim(&self) -> usize {
        match self {
            Space::Discrete(_) => 1,
            Space::Box { low, .. } => low.len(),
        }
    }

    /// Width of the network's input features: Discrete(k) -> k (one-hot), Box -> low.len().
    /// Sizes the first layer of every trunk (ARCHITECTURE.md, "The option policy network": flattened, one-hot for
    /// discrete).
    pub fn feature_dim(&self) -> usize {
        match self {
            Space::Discrete(n) => *n,
            Space::Box { low, .. } => low.len(),
        }
    }

    /// Whether this is a `Discrete` space; the actor picks mixture sampling or option sampling
    /// (ARCHITECTURE.md, "Sampling") from it.
    pub fn is_discrete(&self) -> bool {
        matches!(self, Space::Discrete(_))
    }

    /// Expands `raw` (`n × raw_dim` f32s, row-major) into network features
    /// (`n × feature_dim`, row-major) into `out`: one-hot for discrete values, a copy for boxes.
    /// Returns `false` (leaving `out` unspecified) when the lengths disagree or a discrete
    /// value is not an index of the space, so bad input never panics.
    pub fn write_features(&self, raw: &[f32], out: &mut [f32]) -> bool {
        let (raw_dim, feat_dim) = (self.raw_dim(), self.feature_dim());
        let whole_rows = raw_dim != 0 && raw.len().is_multiple_of(raw_dim);
        if !whole_rows || out.len() != raw.len() / raw_dim * feat_dim {
            return false;
        }
        match self {
            Space::Box { .. } => {
                out.copy_from_slice(raw);
                true
            }
            Space::Discrete(n) => {
                out.fill(0.0);
                for (row, &value) in out.chunks_exact_mut(*n).zip(raw) {
                    match discrete_index(value, *n) {
                        Some(i) => row[i] = 1.0,
                        None => return false,
                    }
                }
                true
            }
        }
    }
}

/// Decodes a discrete value stored as f32 (`2.0` -> `2`), or `None` when it is not an exact
/// non-negative integer below `n`. The one place the index-as-f32 convention is read back.
pub fn discrete_index(value: f32, n: usize) -> Option<usize> {
    if value.is_finite() && value >= 0.0 && value.fract() == 0.0 && (value as f64) < n as f64 {
        Some(value as usize)
    } else {
        None
    }
}

/// Serde for bound vectors: finite values as numbers, infinities and NaN as the strings
/// `"inf"`, `"-inf"`, `"nan"`. JSON has no literal for ∞ and serde_json would silently write
/// `null`, which then fails to read back; this keeps `Space` round-tripping in every format.
pub mod bounds_serde {
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// One bound as it appears on the wire.
    #[derive(Serialize, Deserialize)]
    #[serde(untagged)]
    enum Bound {
        Number(f32),
        Text(String),
    }

    /// Writes the bounds, spelling non-finite values as strings.
    pub fn serialize<S: Serializer>(values: &[f32], serializer: S) -> Result<S::Ok, S::Error> {
        let wire: Vec<Bound> = values
            .iter()
            .map(|&v| {
                if v.is_finite() {
                    Bound::Number(v)
                } else if v.is_nan() {
                    Bound::Text("nan".to_owned())
                } else if v > 0.0 {
                    Bound::Text("inf".to_owned())
                } else {
                    Bound::Text("-inf".to_owned())
                }
            })
            .collect();
        wire.serialize(serializer)
    }

    /// Reads bounds written by [`serialize`] (plain numbers are accepted too).
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<f32>, D::Error> {
        Vec::<Bound>::deserialize(deserializer)?
            .into_iter()
            .map(|b| match b {
                Bound::Number(v) => Ok(v),
                Bound::Text(t) => match t.as_str() {
                    "inf" => Ok(f32::INFINITY),
                    "-inf" => Ok(f32::NEG_INFINITY),
                    "nan" => Ok(f32::NAN),
                    other => Err(D::Error::custom(format!(
                        "bound `{other}` is neither a number nor one of inf, -inf, nan"
                    ))),
                },
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn widths_follow_sb3_flattening() {
        assert_eq!(Space::Discrete(5).raw_dim(), 1);
        assert_eq!(Space::Discrete(5).feature_dim(), 5);
        let b = Space::Box {
            low: vec![-1.0; 3],
            high: vec![1.0; 3],
        };
        assert_eq!(b.raw_dim(), 3);
        assert_eq!(b.feature_dim(), 3);
        assert!(Space::Discrete(2).is_discrete() && !b.is_discrete());
    }

    #[test]
    fn one_hot_features() {
        let s = Space::Discrete(3);
        let mut out = [9.0f32; 6];
        assert!(s.write_features(&[2.0, 0.0], &mut out));
        assert_eq!(out, [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
        assert!(!s.write_features(&[3.0, 0.0], &mut out), "index out of range");
        assert!(!s.write_features(&[0.5, 0.0], &mut out), "not an integer");
        assert!(!s.write_features(&[0.0], &mut out), "wrong length");
    }

    #[test]
    fn discrete_index_rejects_non_indices() {
        assert_eq!(discrete_index(1.0, 2), Some(1));
        assert_eq!(discrete_index(2.0, 2), None);
        assert_eq!(discrete_index(-0.0, 2), Some(0));
        assert_eq!(discrete_index(-1.0, 2), None);
        assert_eq!(discrete_index(f32::NAN, 2), None);
        assert_eq!(discrete_index(f32::INFINITY, usize::MAX), None);
    }

    #[test]
    fn infinite_bounds_round_trip_through_json() {
        let s = Space::Box {
            low: vec![-4.8, f32::NEG_INFINITY],
            high: vec![4.8, f32::INFINITY],
        };
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"-inf\"") && text.contains("\"inf\""), "{text}");
        let back: Space = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
        let bad = r#"{"Box":{"low":["big"],"high":[1.0]}}"#;
        assert!(serde_json::from_str::<Space>(bad).is_err());
    }
}
