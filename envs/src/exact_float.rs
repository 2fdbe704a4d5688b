//! Bit-exact serde for floats kept in env state: `x ↦ x.to_bits()` on the way out,
//! `b ↦ f64::from_bits(b)` on the way in, so `deserialize(serialize(x)) == x` bit for bit.
//!
//! Why not plain numbers: checkpoints must restore a vector env bit-for-bit (ARCHITECTURE.md, "Checkpoints"), but a
//! decimal float written by one library and parsed by another is not guaranteed to read back
//! as the same bits (serde_json's default parser is best-effort to within 1 ulp, and JSON
//! cannot spell ±∞ or NaN at all). Integers always round-trip, in every serde format.
//!
//! Use with `#[serde(with = "exact_float::f64_array")]` etc. on the field.

/// `[f64; N]` as `[u64; N]` bit patterns (the cart-pole state).
pub mod f64_array {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes each value's IEEE-754 bits.
    pub fn serialize<S: Serializer, const N: usize>(values: &[f64; N], serializer: S) -> Result<S::Ok, S::Error> {
        let bits: Vec<u64> = values.iter().map(|v| v.to_bits()).collect();
        bits.serialize(serializer)
    }

    /// Reads the bits back; a wrong count is a data error, not a panic.
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(deserializer: D) -> Result<[f64; N], D::Error> {
        let bits = Vec::<u64>::deserialize(deserializer)?;
        let got = bits.len();
        let values: Vec<f64> = bits.into_iter().map(f64::from_bits).collect();
        values
            .try_into()
            .map_err(|_| serde::de::Error::invalid_length(got, &format!("{N} f64 bit patterns").as_str()))
    }
}

/// `f64` as its `u64` bit pattern (running episode returns).
pub mod f64_scalar {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes the value's IEEE-754 bits.
    pub fn serialize<S: Serializer>(value: &f64, serializer: S) -> Result<S::Ok, S::Error> {
        value.to_bits().serialize(serializer)
    }

    /// Reads the bits back.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<f64, D::Error> {
        u64::deserialize(deserializer).map(f64::from_bits)
    }
}

/// `Vec<f64>` as `Vec<u64>` bit patterns (per-env episode returns).
pub mod f64_vec {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes each value's IEEE-754 bits.
    pub fn serialize<S: Serializer>(values: &[f64], serializer: S) -> Result<S::Ok, S::Error> {
        values
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<u64>>()
            .serialize(serializer)
    }

    /// Reads the bits back.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<f64>, D::Error> {
        Ok(Vec::<u64>::deserialize(deserializer)?
            .into_iter()
            .map(f64::from_bits)
            .collect())
    }
}

/// `Vec<f32>` as `Vec<u32>` bit patterns (the current observation buffer).
pub mod f32_vec {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// Writes each value's IEEE-754 bits.
    pub fn serialize<S: Serializer>(values: &[f32], serializer: S) -> Result<S::Ok, S::Error> {
        values
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<u32>>()
            .serialize(serializer)
    }

    /// Reads the bits back.
    pub fn deserialize<'de, D: Deserializer<'de>>(deserializer: D) -> Result<Vec<f32>, D::Error> {
        Ok(Vec::<u32>::deserialize(deserializer)?
            .into_iter()
            .map(f32::from_bits)
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Serialize, Deserialize, Debug)]
    struct Probe {
        #[serde(with = "super::f64_array")]
        state: [f64; 3],
        #[serde(with = "super::f64_scalar")]
        ret: f64,
        #[serde(with = "super::f64_vec")]
        rets: Vec<f64>,
        #[serde(with = "super::f32_vec")]
        obs: Vec<f32>,
    }

    #[test]
    fn awkward_values_round_trip_bit_for_bit() {
        // Subnormal, 1 ulp above 0.1, -0.0, infinities and NaN: all must keep their bits.
        let awkward = [f64::from_bits(1), f64::from_bits(0.1f64.to_bits() + 1), -0.0];
        let p = Probe {
            state: awkward,
            ret: f64::NEG_INFINITY,
            rets: vec![f64::NAN, 1e308, -0.0],
            obs: vec![f32::from_bits(0x0000_0001), -0.0, f32::INFINITY, 0.1],
        };
        let text = serde_json::to_string(&p).unwrap();
        let back: Probe = serde_json::from_str(&text).unwrap();
        let bits64 = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let bits32 = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits64(&back.state), bits64(&p.state));
        assert_eq!(back.ret.to_bits(), p.ret.to_bits());
        assert_eq!(bits64(&back.rets), bits64(&p.rets));
        assert_eq!(bits32(&back.obs), bits32(&p.obs));
    }

    #[test]
    fn wrong_array_length_is_an_error() {
        let text = r#"{"state":[1,2],"ret":0,"rets":[],"obs":[]}"#;
        assert!(serde_json::from_str::<Probe>(text).is_err());
    }
}
