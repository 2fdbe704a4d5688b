//! Seeds' learning curves → one mean curve with a min–max band, as the paper draws them
//! ("the mean (solid line) and the min-max range (colored shadow)").
//!
//! Seeds need not log at the same env steps (another n_envs × n_steps, a distributed run's
//! uneven rollouts), so every curve is resampled onto one common grid first: evenly spaced
//! env steps over the range every seed covers (from the latest first point to the earliest
//! last point), each curve linearly interpolated between its own two neighbouring rows. Rows
//! before a seed's first finished episode (NaN return) are dropped.

/// A resampled group of curves.
#[derive(Clone, Debug, PartialEq)]
pub struct Band {
    /// The common env-step grid.
    pub x: Vec<f64>,
    /// Mean over curves at each grid point.
    pub mean: Vec<f64>,
    /// Lowest curve at each grid point.
    pub min: Vec<f64>,
    /// Highest curve at each grid point.
    pub max: Vec<f64>,
}

/// The band of `curves` (each a list of `(env_steps, return)` in increasing env steps) on a
/// grid of at most `points` points; `None` when some curve has no finite point or the curves
/// share no range of env steps.
pub fn band(curves: &[Vec<(f64, f64)>], points: usize) -> Option<Band> {
    let clean: Vec<Vec<(f64, f64)>> = curves
        .iter()
        .map(|c| {
            c.iter()
                .copied()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect()
        })
        .collect();
    if clean.is_empty() || clean.iter().any(Vec::is_empty) {
        return None;
    }
    let lo = clean.iter().map(|c| c[0].0).fold(f64::NEG_INFINITY, f64::max);
    let hi = clean.iter().map(|c| c[c.len() - 1].0).fold(f64::INFINITY, f64::min);
    if lo > hi {
        return None;
    }
    // No finer than the densest curve: more points would only interpolate straight lines.
    let densest = clean.iter().map(Vec::len).max().unwrap_or(1);
    let n = if hi > lo { points.min(densest).max(2) } else { 1 };
    let x: Vec<f64> = (0..n)
        .map(|i| {
            if n == 1 {
                lo
            } else {
                lo + (hi - lo) * i as f64 / (n - 1) as f64
            }
        })
        .collect();
    let mut out = Band {
        mean: Vec::with_capacity(n),
        min: Vec::with_capacity(n),
        max: Vec::with_capacity(n),
        x,
    };
    for &at in &out.x {
        let ys: Vec<f64> = clean.iter().map(|c| interpolate(c, at)).collect();
        out.mean.push(ys.iter().sum::<f64>() / ys.len() as f64);
        out.min.push(ys.iter().copied().fold(f64::INFINITY, f64::min));
        out.max.push(ys.iter().copied().fold(f64::NEG_INFINITY, f64::max));
    }
    Some(out)
}

/// The band of evaluation curves, each a list of `(env_steps, mean, std)`: the mean line is
/// [`band`]'s of the means, the shadow reaches from the lowest `mean − std` to the highest
/// `mean + std` over the curves, so one run shows the spread of its own episodes. Points with a
/// non-finite value are dropped first, so the three curves share one grid.
pub fn with_spread(curves: &[Vec<(f64, f64, f64)>], points: usize) -> Option<Band> {
    let finite: Vec<Vec<(f64, f64, f64)>> = curves
        .iter()
        .map(|c| {
            c.iter()
                .copied()
                .filter(|(x, m, s)| x.is_finite() && m.is_finite() && s.is_finite())
                .collect()
        })
        .collect();
    let shifted = |by: f64| -> Vec<Vec<(f64, f64)>> {
        finite
            .iter()
            .map(|c| c.iter().map(|&(x, m, s)| (x, m + by * s)).collect())
            .collect()
    };
    let mut out = band(&shifted(0.0), points)?;
    out.min = band(&shifted(-1.0), points)?.min;
    out.max = band(&shifted(1.0), points)?.max;
    Some(out)
}

/// `curve` at `x` (within its range), linear between the rows either side.
fn interpolate(curve: &[(f64, f64)], x: f64) -> f64 {
    let right = curve.partition_point(|&(cx, _)| cx < x);
    if right == 0 {
        return curve[0].1;
    }
    if right == curve.len() {
        return curve[curve.len() - 1].1;
    }
    let (x0, y0) = curve[right - 1];
    let (x1, y1) = curve[right];
    if x1 == x0 {
        y1
    } else {
        y0 + (y1 - y0) * (x - x0) / (x1 - x0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_on_different_grids_are_resampled_onto_their_common_range() {
        // Seed a logs every 10 steps, seed b every 20 from 20; both are straight lines.
        let a: Vec<(f64, f64)> = (1..=10).map(|i| (10.0 * i as f64, i as f64)).collect();
        let b: Vec<(f64, f64)> = (1..=4).map(|i| (20.0 * i as f64, 0.0)).collect();
        let band = band(&[a, b], 100).unwrap();
        assert_eq!(band.x.len(), 10, "no finer than the densest curve");
        assert_eq!((band.x[0], band.x[9]), (20.0, 80.0), "the range both cover");
        // a(x) = x / 10, b(x) = 0.
        for (i, &x) in band.x.iter().enumerate() {
            assert!((band.max[i] - x / 10.0).abs() < 1e-12);
            assert_eq!(band.min[i], 0.0);
            assert!((band.mean[i] - x / 20.0).abs() < 1e-12);
        }
    }

    #[test]
    fn an_eval_band_spans_mean_minus_std_to_mean_plus_std() {
        let a = vec![(100.0, 1.0, 0.5), (200.0, 2.0, 0.0)];
        let b = vec![(100.0, 0.0, 1.0), (200.0, 1.0, 2.0)];
        let band = with_spread(&[a, b], 10).unwrap();
        assert_eq!(band.x, vec![100.0, 200.0]);
        assert_eq!(band.mean, vec![0.5, 1.5]);
        assert_eq!(band.min, vec![-1.0, -1.0]);
        assert_eq!(band.max, vec![1.5, 3.0]);
        let one = with_spread(&[vec![(50.0, 3.0, 1.0)]], 10).unwrap();
        assert_eq!((one.x, one.min, one.max), (vec![50.0], vec![2.0], vec![4.0]));
    }

    #[test]
    fn nan_rows_are_dropped_and_disjoint_curves_have_no_band() {
        let a = vec![(10.0, f64::NAN), (20.0, 1.0), (30.0, 3.0)];
        let b = vec![(20.0, 1.0), (30.0, 1.0)];
        let band = band(&[a.clone(), b], 10).unwrap();
        assert_eq!(band.x, vec![20.0, 30.0]);
        assert_eq!(band.mean, vec![1.0, 2.0]);
        assert_eq!(super::band(&[a, vec![(40.0, 1.0)]], 10), None);
        assert_eq!(super::band(&[vec![(1.0, f64::NAN)]], 10), None);
    }
}
