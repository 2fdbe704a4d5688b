//! Test-only inputs for the unit tests beside the math: random streams that satisfy the
//! trajectory invariants, and the independent reference vectors committed with this crate.
//!
//! Reference folder: `common/tests/data/option_math` (`CARGO_MANIFEST_DIR/tests/data/option_math`),
//! the same files `tests/option_math.rs` checks field by field; the format is described in
//! `docs/testing.md`.
use std::ops::Deref;
use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use super::stream::StreamInputs;
use super::zeta::zeta_forward_owned;

/// One stream's arrays in precision F with its γ and λ, owned by a test so that it can hand the
/// backward passes a [`StreamInputs`] view as often as it likes.
pub(crate) struct OwnedStream<F> {
    pub n: usize,
    pub gamma: F,
    pub gae_lambda: F,
    pub zeta: Vec<F>,
    pub log_pi: Vec<F>,
    pub psi: Vec<F>,
    pub reward: Vec<F>,
    pub done: Vec<bool>,
    pub value: Vec<F>,
    pub value_next: Vec<F>,
}

impl<F: Copy> OwnedStream<F> {
    /// The stream as the backward passes see it.
    pub fn inputs(&self) -> StreamInputs<'_, F> {
        StreamInputs {
            n: self.n,
            gamma: self.gamma,
            gae_lambda: self.gae_lambda,
            zeta: &self.zeta,
            log_pi: &self.log_pi,
            psi: &self.psi,
            reward: &self.reward,
            done: &self.done,
            value: &self.value,
            value_next: &self.value_next,
        }
    }
}

/// A random stream in f64 (γ = 0.99, λ = 0.95) with ζ and α produced by the forward from a
/// random ζ_0; its arrays and [`OwnedStream::inputs`] are reached through `Deref`.
pub(crate) struct RandomStream {
    pub stream: OwnedStream<f64>,
    pub zeta_after: Vec<f64>,
    pub alpha: Vec<f64>,
}

impl Deref for RandomStream {
    type Target = OwnedStream<f64>;

    fn deref(&self) -> &OwnedStream<f64> {
        &self.stream
    }
}

impl RandomStream {
    /// Ψ like the model's: sticky `(1−gate)·I + gate·softmax`, smoothed by 1e−8/n; episodes end
    /// with probability 0.08 per step, half terminated (Vnext = 0), half truncated.
    pub fn new(n: usize, t_len: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let log_pi: Vec<f64> = (0..t_len * n).map(|_| rng.random_range(0.05..1.0f64).ln()).collect();
        let mut psi = vec![0.0; t_len * n * n];
        for row in psi.chunks_exact_mut(n) {
            let gate: f64 = rng.random();
            row.iter_mut().for_each(|x| *x = rng.random_range(-2.0..2.0f64).exp());
            let total: f64 = row.iter().sum();
            row.iter_mut().for_each(|x| *x = gate * *x / total);
        }
        for (k, row) in psi.chunks_exact_mut(n).enumerate() {
            let gate: f64 = row.iter().sum();
            row[k % n] += 1.0 - gate;
            row.iter_mut().for_each(|x| *x = (1.0 - 1e-8) * *x + 1e-8 / n as f64);
        }
        let reward: Vec<f64> = (0..t_len).map(|_| rng.random_range(-1.0..1.0)).collect();
        let value: Vec<f64> = (0..t_len * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut done = vec![false; t_len];
        let mut value_next = vec![0.0; t_len * n];
        for t in 0..t_len {
            done[t] = rng.random_bool(0.08);
            let terminated = done[t] && rng.random_bool(0.5);
            for z in 0..n {
                value_next[t * n + z] = if terminated {
                    0.0
                } else if done[t] || t + 1 == t_len {
                    rng.random_range(-1.0..1.0)
                } else {
                    value[(t + 1) * n + z]
                };
            }
        }
        let mut zeta0: Vec<f64> = (0..n).map(|_| rng.random_range(0.1..1.0)).collect();
        let total: f64 = zeta0.iter().sum();
        zeta0.iter_mut().for_each(|x| *x /= total);
        let (zeta, alpha, zeta_after) = zeta_forward_owned(n, &zeta0, &log_pi, &psi, &done);
        Self {
            stream: OwnedStream {
                n,
                gamma: 0.99,
                gae_lambda: 0.95,
                zeta,
                log_pi,
                psi,
                reward,
                done,
                value,
                value_next,
            },
            zeta_after,
            alpha,
        }
    }
}

/// The committed reference vectors, inside this crate so a clone of the repository alone has them.
pub(crate) fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/option_math")
}

/// One reference vector file, inputs flattened row-major; expected fields looked up by name.
pub(crate) struct ReferenceCase {
    pub n: usize,
    pub gamma: f64,
    pub gae_lambda: f64,
    pub zeta0: Vec<f64>,
    pub log_pi: Vec<f64>,
    pub psi: Vec<f64>,
    pub reward: Vec<f64>,
    pub done: Vec<bool>,
    pub value: Vec<f64>,
    pub value_next: Vec<f64>,
    expected: Value,
}

fn flatten(v: &Value, out: &mut Vec<f64>) {
    match v {
        Value::Array(items) => items.iter().for_each(|x| flatten(x, out)),
        other => out.push(other.as_f64().expect("reference vectors hold numbers")),
    }
}

fn flat(v: &Value, key: &str) -> Vec<f64> {
    let mut out = Vec::new();
    flatten(v.get(key).unwrap_or_else(|| panic!("missing field {key}")), &mut out);
    out
}

impl ReferenceCase {
    /// Loads `name` from the crate's reference folder; a missing file is a test failure.
    pub fn load(name: &str) -> Self {
        let path = reference_dir().join(name);
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let json: Value = serde_json::from_str(&text).expect("valid JSON");
        let inp = &json["inputs"];
        let terminated = flat(inp, "terminated");
        let truncated = flat(inp, "truncated");
        Self {
            n: inp["n_options"].as_u64().expect("n_options") as usize,
            gamma: inp["gamma"].as_f64().expect("gamma"),
            gae_lambda: inp["gae_lambda"].as_f64().expect("gae_lambda"),
            zeta0: flat(inp, "zeta0"),
            log_pi: flat(inp, "log_pi"),
            psi: flat(inp, "psi"),
            reward: flat(inp, "reward"),
            done: terminated
                .iter()
                .zip(&truncated)
                .map(|(&a, &b)| a > 0.5 || b > 0.5)
                .collect(),
            value: flat(inp, "value"),
            value_next: flat(inp, "value_next"),
            expected: json["expected"].clone(),
        }
    }

    /// An expected output, flattened.
    pub fn expected(&self, key: &str) -> Vec<f64> {
        flat(&self.expected, key)
    }
}
