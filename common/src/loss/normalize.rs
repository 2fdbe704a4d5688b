//! Advantage normalisation (SB3): `x̂ = (x − mean(x)) / (std(x) + 1e−8)` over every entry of
//! the minibatch, with the unbiased standard deviation (torch's `std()` default).
//!
//! SOAP normalises G over all (sample, z') entries, PPOEM Q over all (sample, z, z') entries,
//! PPO A over samples. Like SB3, a single entry is left as is (its std is undefined).

use candle_core::{DType, Tensor};

/// Added to the standard deviation before dividing (SB3).
pub const NORM_EPS: f64 = 1e-8;

/// The advantages normalised over all their entries (constants: no gradient flows).
pub fn normalize_adv(adv: &Tensor) -> candle_core::Result<Tensor> {
    match moments(adv)? {
        Some((mean, std)) => {
            let scale = 1.0 / (std + NORM_EPS);
            adv.detach().affine(scale, -mean * scale)
        }
        None => Ok(adv.detach()),
    }
}

/// The advantages divided by their standard deviation (+1e−8) without re-centring, for an
/// advantage whose baseline already centres it (PPOC's option policy, `algo/ppoc/loss.rs`): unit
/// scale like [`normalize_adv`], sign and zero kept. A single entry is left as is.
pub fn scale_adv(adv: &Tensor) -> candle_core::Result<Tensor> {
    match moments(adv)? {
        Some((_, std)) => adv.detach().affine(1.0 / (std + NORM_EPS), 0.0),
        None => Ok(adv.detach()),
    }
}

/// Mean and unbiased standard deviation over all entries, `None` below two entries.
fn moments(adv: &Tensor) -> candle_core::Result<Option<(f64, f64)>> {
    let count = adv.elem_count();
    if count < 2 {
        return Ok(None);
    }
    let values = adv.to_dtype(DType::F64)?.flatten_all()?.to_vec1::<f64>()?;
    let mean = values.iter().sum::<f64>() / count as f64;
    let var = values.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (count - 1) as f64;
    Ok(Some((mean, var.sqrt())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn matches_hand_computed_values() {
        // [1, 2, 3, 4]: mean 2.5, unbiased std √(5/3) = 1.2909944487358056.
        let x = Tensor::new(&[[1f32, 2.], [3., 4.]], &Device::Cpu).unwrap();
        let got = normalize_adv(&x)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let s = 1.290_994_448_735_805_6 + 1e-8;
        let want = [-1.5 / s, -0.5 / s, 0.5 / s, 1.5 / s];
        for (g, w) in got.iter().zip(want) {
            assert!((f64::from(*g) - w).abs() < 1e-6, "{g} vs {w}");
        }
    }

    #[test]
    fn scale_keeps_the_mean() {
        let x = Tensor::new(&[1f32, 2., 3., 4.], &Device::Cpu).unwrap();
        let got = scale_adv(&x).unwrap().to_vec1::<f32>().unwrap();
        let s = 1.290_994_448_735_805_6 + 1e-8;
        for (g, w) in got.iter().zip([1.0 / s, 2.0 / s, 3.0 / s, 4.0 / s]) {
            assert!((f64::from(*g) - w).abs() < 1e-6, "{g} vs {w}");
        }
        let one = Tensor::new(&[-3.5f32], &Device::Cpu).unwrap();
        assert_eq!(scale_adv(&one).unwrap().to_vec1::<f32>().unwrap(), vec![-3.5]);
    }

    #[test]
    fn single_entry_and_constant_inputs_stay_finite() {
        let one = Tensor::new(&[3.5f32], &Device::Cpu).unwrap();
        assert_eq!(normalize_adv(&one).unwrap().to_vec1::<f32>().unwrap(), vec![3.5]);
        let flat = Tensor::new(&[2f32, 2., 2.], &Device::Cpu).unwrap();
        assert_eq!(
            normalize_adv(&flat).unwrap().to_vec1::<f32>().unwrap(),
            vec![0.0, 0.0, 0.0]
        );
    }
}
