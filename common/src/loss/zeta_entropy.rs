//! The belief-weighted entropy bonus (`options.ent_zeta_weight`, ARCHITECTURE.md §14.6): SB3's
//! bonus `ent_coef·mean_z H(π_θ(·|s,z))` of §5.1, with each sample's term scaled by how little
//! the belief knows there, `w_t = H(ζ_t) / ln n` (1 for a uniform ζ, 0 for a one-hot one).
//!
//! Why: on the corridor the options' answers collapse onto one while ζ still carries nothing of
//! the cue (§14.2), and a constant bonus large enough to keep them apart also caps the answers
//! once the memory has formed. ζ_t is the forward recursion's belief (eq. 19), sharpened both by
//! the cue's routing and by the evidence of actions the options disagree on; so the weight is
//! largest exactly while the options agree and the cue is not routed, and it fades as ζ becomes
//! decisive. ζ is a constant of the rollout (recorded by the actor), so the weight carries no
//! gradient; the term's gradient is the plain bonus's, per sample times w_t.

use candle_core::Tensor;

/// ζ entries below this count as 0 in `ζ·ln ζ` (whose limit at 0 is 0).
const ZETA_FLOOR: f32 = 1e-30;

/// `H(ζ) / ln n` of one belief (n = `zeta.len()`), in [0, 1]; 1 when n = 1 (no belief to be
/// unsure of, so the bonus is the plain one).
pub fn belief_weight(zeta: &[f32]) -> f32 {
    if zeta.len() < 2 {
        return 1.0;
    }
    let h: f32 = zeta.iter().map(|&p| -p * p.max(ZETA_FLOOR).ln()).sum();
    h / (zeta.len() as f32).ln()
}

/// The per-sample weights `H(ζ_b) / ln n` of a (B, n) belief, as a (B) tensor (no gradient).
pub fn belief_weights(zeta: &Tensor) -> candle_core::Result<Tensor> {
    let n = zeta.dim(1)?;
    let zeta = zeta.detach();
    if n < 2 {
        return zeta.ones_like()?.sum(1);
    }
    let h = zeta
        .mul(&zeta.clamp(ZETA_FLOOR, f32::INFINITY)?.log()?)?
        .sum(1)?
        .neg()?;
    h.affine(1.0 / (n as f64).ln(), 0.0)
}

/// `(mean H, bonus)` for a (B, n) per-option entropy: the logged mean entropy, and the entropy
/// the bonus rewards, `mean_b w_b·mean_z H` when `weighted` (else the mean itself).
pub fn entropy_terms(entropy: &Tensor, zeta: &Tensor, weighted: bool) -> candle_core::Result<(Tensor, Tensor)> {
    let mean = entropy.mean_all()?;
    if !weighted {
        return Ok((mean.clone(), mean));
    }
    let w = belief_weights(zeta)?.unsqueeze(1)?;
    Ok((mean, entropy.broadcast_mul(&w)?.mean_all()?))
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Tensor};

    use super::*;

    #[test]
    fn weight_is_the_normalised_belief_entropy() {
        assert!((belief_weight(&[0.25; 4]) - 1.0).abs() < 1e-6);
        assert_eq!(belief_weight(&[1.0, 0.0, 0.0, 0.0]), 0.0);
        // Two of four options equally likely: ln 2 / ln 4 = 1/2.
        assert!((belief_weight(&[0.5, 0.5, 0.0, 0.0]) - 0.5).abs() < 1e-6);
        assert_eq!(belief_weight(&[1.0]), 1.0);
        let rows = [[0.25f32; 4], [0.7, 0.1, 0.1, 0.1], [0.0, 0.0, 1.0, 0.0]];
        let t = Tensor::from_iter(rows.iter().flatten().copied(), &Device::Cpu)
            .unwrap()
            .reshape((3, 4))
            .unwrap();
        let w = belief_weights(&t).unwrap().to_vec1::<f32>().unwrap();
        for (row, got) in rows.iter().zip(w) {
            assert!((belief_weight(row) - got).abs() < 1e-6, "{row:?}: {got}");
        }
    }

    #[test]
    fn bonus_weights_each_sample_by_its_belief() {
        let entropy = Tensor::new(&[[0.6f32, 0.2], [0.4, 0.8]], &Device::Cpu).unwrap();
        let zeta = Tensor::new(&[[0.5f32, 0.5], [1.0, 0.0]], &Device::Cpu).unwrap();
        let (mean, bonus) = entropy_terms(&entropy, &zeta, true).unwrap();
        let (mean, bonus) = (mean.to_scalar::<f32>().unwrap(), bonus.to_scalar::<f32>().unwrap());
        assert!((mean - 0.5).abs() < 1e-6);
        // Sample 0 has w = 1 (uniform over two), sample 1 w = 0: (0.6 + 0.2) / 4.
        assert!((bonus - 0.2).abs() < 1e-6, "{bonus}");
        let (_, plain) = entropy_terms(&entropy, &zeta, false).unwrap();
        assert_eq!(plain.to_scalar::<f32>().unwrap(), mean);
    }
}
