//! SB3's `RunningMeanStd`: running per-component mean and variance of a stream of batches,
//! combined with the parallel-moments formula (Chan et al.):
//!
//! ```text
//! δ = μ_b − μ,  N = n + n_b
//! μ ← μ + δ·n_b / N
//! σ² ← (σ²·n + σ²_b·n_b + δ²·n·n_b / N) / N,   n ← N
//! ```
//! where (μ_b, σ²_b, n_b) are the batch's mean, population variance and size. It starts at
//! μ = 0, σ² = 1, n = 1e−4 (SB3's `epsilon`), so the first batch all but replaces it.
//! The same formula merges two sets of statistics gathered on disjoint data ([`RunningMeanStd::merge`]),
//! which is how a learner folds in the statistics its actors report.
use serde::{Deserialize, Serialize};

use soap_envs::exact_float;

/// SB3's initial count: a prior of weight 1e−4 on (μ = 0, σ² = 1).
pub const INITIAL_COUNT: f64 = 1e-4;

/// Running mean and variance per component, in f64 (as SB3 keeps them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningMeanStd {
    #[serde(with = "exact_float::f64_vec")]
    mean: Vec<f64>,
    #[serde(with = "exact_float::f64_vec")]
    var: Vec<f64>,
    #[serde(with = "exact_float::f64_scalar")]
    count: f64,
}

impl RunningMeanStd {
    /// SB3's fresh statistics for `dim` components: μ = 0, σ² = 1, n = 1e−4.
    pub fn new(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: INITIAL_COUNT,
        }
    }

    /// Statistics of exactly one batch (no prior): what an actor reports for the data it saw.
    pub fn from_batch(dim: usize, batch: &[f64]) -> Self {
        let (mean, var, count) = batch_moments(dim, batch);
        Self { mean, var, count }
    }

    /// Statistics as another process holds them (a report or broadcast off the wire); `None`
    /// when `mean` and `var` differ in length. The values are taken as they are: a receiver
    /// bounds them before merging.
    pub fn from_parts(mean: Vec<f64>, var: Vec<f64>, count: f64) -> Option<Self> {
        (mean.len() == var.len()).then_some(Self { mean, var, count })
    }

    /// Components.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Running mean μ.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Running population variance σ².
    pub fn var(&self) -> &[f64] {
        &self.var
    }

    /// Samples seen, plus the 1e−4 prior.
    pub fn count(&self) -> f64 {
        self.count
    }

    /// `update(arr)`: folds in a batch of `batch.len() / dim` rows (row-major). An empty
    /// batch or a length that is not a whole number of rows leaves the statistics unchanged.
    pub fn update(&mut self, batch: &[f64]) {
        let dim = self.dim();
        let whole_rows = dim != 0 && !batch.is_empty() && batch.len().is_multiple_of(dim);
        if !whole_rows {
            return;
        }
        let (mean, var, count) = batch_moments(dim, batch);
        self.update_from_moments(&mean, &var, count);
    }

    /// Merges statistics gathered on other, disjoint data (e.g. an actor's
    /// [`RunningMeanStd::from_batch`] reports): the parallel formula with the other's moments.
    /// Statistics of another dimension are ignored.
    pub fn merge(&mut self, other: &RunningMeanStd) {
        if other.dim() == self.dim() {
            self.update_from_moments(&other.mean, &other.var, other.count);
        }
    }

    /// SB3's `update_from_moments`, operation for operation.
    /// The moments of the data merged in since `earlier` (the inverse of [`Self::merge`]):
    /// what an actor reports. `None` when nothing was added or the dimensions differ.
    pub fn since(&self, earlier: &RunningMeanStd) -> Option<RunningMeanStd> {
        let count = self.count - earlier.count;
        if self.dim() != earlier.dim() || count <= 0.0 {
            return None;
        }
        let mut mean = Vec::with_capacity(self.dim());
        let mut var = Vec::with_capacity(self.dim());
        for i in 0..self.dim() {
            let m = (self.count * self.mean[i] - earlier.count * earlier.mean[i]) / count;
            let delta = m - earlier.mean[i];
            let m2 = self.var[i] * self.count
                - earlier.var[i] * earlier.count
                - delta * delta * earlier.count * count / self.count;
            mean.push(m);
            var.push((m2 / count).max(0.0));
        }
        Some(Self { mean, var, count })
    }

    fn update_from_moments(&mut self, batch_mean: &[f64], batch_var: &[f64], batch_count: f64) {
        let tot_count = self.count + batch_count;
        for ((mean, var), (&b_mean, &b_var)) in self
            .mean
            .iter_mut()
            .zip(&mut self.var)
            .zip(batch_mean.iter().zip(batch_var))
        {
            let delta = b_mean - *mean;
            let new_mean = *mean + delta * batch_count / tot_count;
            let m_a = *var * self.count;
            let m_b = b_var * batch_count;
            let m_2 = m_a + m_b + delta * delta * self.count * batch_count / tot_count;
            *mean = new_mean;
            *var = m_2 / tot_count;
        }
        self.count += batch_count;
    }
}

/// Mean, population variance (`np.var`, two passes) and row count of a row-major batch.
fn batch_moments(dim: usize, batch: &[f64]) -> (Vec<f64>, Vec<f64>, f64) {
    let rows = batch.len().checked_div(dim).unwrap_or(0);
    let n = rows as f64;
    let mut mean = vec![0.0; dim];
    for row in batch.chunks_exact(dim.max(1)) {
        for (m, &x) in mean.iter_mut().zip(row) {
            *m += x;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = vec![0.0; dim];
    for row in batch.chunks_exact(dim.max(1)) {
        for ((v, &x), &m) in var.iter_mut().zip(row).zip(&mean) {
            *v += (x - m) * (x - m);
        }
    }
    var.iter_mut().for_each(|v| *v /= n);
    (mean, var, n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Direct two-pass mean and population variance of all rows at once, per component.
    fn two_pass(dim: usize, rows: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let column = |j: usize| rows.iter().skip(j).step_by(dim).copied().collect::<Vec<f64>>();
        (0..dim)
            .map(|j| {
                let c = column(j);
                let mean = c.iter().sum::<f64>() / c.len() as f64;
                let var = c.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / c.len() as f64;
                (mean, var)
            })
            .unzip()
    }

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol * (1.0 + y.abs()))
    }

    fn data(seed: u64, rows: usize, dim: usize) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..rows * dim)
            .map(|k| rng.random_range(-3.0..5.0) * (1.0 + (k % dim) as f64))
            .collect()
    }

    #[test]
    fn running_stats_equal_a_two_pass_computation() {
        let dim = 3;
        let all = data(1, 500, dim);
        let mut rms = RunningMeanStd::new(dim);
        // Uneven batches, as vectorised steps and rollouts give them.
        let mut at = 0;
        for (k, size) in [1usize, 7, 16, 1, 75, 200].iter().cycle().enumerate() {
            if at == all.len() / dim {
                break;
            }
            let take = (*size).min(all.len() / dim - at);
            rms.update(&all[at * dim..(at + take) * dim]);
            at += take;
            assert!(k < 1000);
        }
        let (mean, var) = two_pass(dim, &all);
        // The 1e−4 prior shifts the moments by O(1e−4 / 500).
        assert!(close(rms.mean(), &mean, 1e-6), "{:?} vs {mean:?}", rms.mean());
        assert!(close(rms.var(), &var, 1e-6), "{:?} vs {var:?}", rms.var());
        assert!((rms.count() - (500.0 + INITIAL_COUNT)).abs() < 1e-9);
    }

    #[test]
    fn the_first_update_matches_the_prior_weighted_formula() {
        // With one batch: μ = μ_b·n_b/N, σ² = (1e−4 + σ²_b·n_b + μ_b²·1e−4·n_b/N) / N.
        let batch = [1.0, 2.0, 4.0, 7.0];
        let mut rms = RunningMeanStd::new(1);
        rms.update(&batch);
        let (mb, vb, n) = (3.5, 5.25, 4.0);
        let tot = n + INITIAL_COUNT;
        assert_eq!(rms.mean()[0], 0.0 + mb * n / tot);
        let expected_var = (1.0 * INITIAL_COUNT + vb * n + mb * mb * INITIAL_COUNT * n / tot) / tot;
        assert_eq!(rms.var()[0], expected_var);
    }

    #[test]
    fn merging_reports_equals_seeing_all_data() {
        let dim = 2;
        let (a, b) = (data(2, 300, dim), data(3, 120, dim));
        let mut merged = RunningMeanStd::new(dim);
        merged.merge(&RunningMeanStd::from_batch(dim, &a));
        merged.merge(&RunningMeanStd::from_batch(dim, &b));
        let mut direct = RunningMeanStd::new(dim);
        direct.update(&[a.clone(), b.clone()].concat());
        assert!(close(merged.mean(), direct.mean(), 1e-12));
        assert!(close(merged.var(), direct.var(), 1e-12));
        assert_eq!(merged.count(), direct.count());
        merged.merge(&RunningMeanStd::new(3));
        assert_eq!(merged.dim(), dim, "a report of another width is ignored");
    }

    #[test]
    fn checkpoint_round_trip_is_bit_exact() {
        let mut rms = RunningMeanStd::new(4);
        rms.update(&data(4, 33, 4));
        let back: RunningMeanStd = serde_json::from_str(&serde_json::to_string(&rms).unwrap()).unwrap();
        assert_eq!(back, rms);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(back.var()), bits(rms.var()));
    }
}
