//! The full SOAP backward (per-option GAE with Ψ, then GOA) in f32 for n = 4 options and
//! 8 envs × 2048 steps, the paper's corridor/MuJoCo rollout size per update.
//!
//! Throughput is reported twice: in option-steps (8·2048·4 per iteration) and in env-steps
//! (8·2048 per iteration). Run with `cargo bench -p soap-common --bench goa`.
use std::hint::black_box;

use criterion::{Criterion, Throughput};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use soap_common::option_math::{alpha_from, goa, soap_gae, zeta_forward_owned, StreamInputs};

const N_OPTIONS: usize = 4;
const N_ENVS: usize = 8;
const N_STEPS: usize = 2048;

/// One environment stream with the recorded fields of ARCHITECTURE.md, "What a step records" and preallocated outputs.
struct Stream {
    zeta: Vec<f32>,
    alpha: Vec<f32>,
    log_pi: Vec<f32>,
    psi: Vec<f32>,
    reward: Vec<f32>,
    done: Vec<bool>,
    value: Vec<f32>,
    value_next: Vec<f32>,
    adv: Vec<f32>,
    q: Vec<f32>,
    returns: Vec<f32>,
    g: Vec<f32>,
}

impl Stream {
    /// Sticky Ψ like the model's, episodes of ~50 steps, ζ and α from the causal forward.
    fn random(seed: u64) -> Self {
        let (n, t_len) = (N_OPTIONS, N_STEPS);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let log_pi: Vec<f32> = (0..t_len * n).map(|_| rng.random_range(0.05f32..1.0).ln()).collect();
        let mut psi = vec![0.0f32; t_len * n * n];
        for (k, row) in psi.chunks_exact_mut(n).enumerate() {
            let gate: f32 = rng.random_range(0.0..0.5);
            row.iter_mut().for_each(|x| *x = rng.random_range(0.1f32..1.0));
            let total: f32 = row.iter().sum();
            row.iter_mut().for_each(|x| *x *= gate / total);
            row[k % n] += 1.0 - gate;
        }
        let reward: Vec<f32> = (0..t_len).map(|_| rng.random_range(-1.0..1.0)).collect();
        let done: Vec<bool> = (0..t_len).map(|_| rng.random_bool(0.02)).collect();
        let value: Vec<f32> = (0..t_len * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let value_next: Vec<f32> = (0..t_len * n)
            .map(|i| {
                if i + n < t_len * n && !done[i / n] {
                    value[i + n]
                } else {
                    0.0
                }
            })
            .collect();
        let zeta0 = [1.0 / n as f32; N_OPTIONS];
        let (zeta, mut alpha, _) = zeta_forward_owned(n, &zeta0, &log_pi, &psi, &done);
        alpha_from(n, &zeta, &log_pi, &psi, &mut alpha);
        Self {
            zeta,
            alpha,
            log_pi,
            psi,
            reward,
            done,
            value,
            value_next,
            adv: vec![0.0; t_len * n],
            q: vec![0.0; t_len * n * n],
            returns: vec![0.0; t_len * n],
            g: vec![0.0; t_len * n],
        }
    }

    /// soap_gae then goa, into the preallocated buffers.
    fn backward(&mut self) {
        let inp = StreamInputs {
            n: N_OPTIONS,
            gamma: 0.99,
            gae_lambda: 0.95,
            zeta: &self.zeta,
            log_pi: &self.log_pi,
            psi: &self.psi,
            reward: &self.reward,
            done: &self.done,
            value: &self.value,
            value_next: &self.value_next,
        };
        soap_gae(&inp, &mut self.adv, &mut self.q, &mut self.returns);
        goa(&inp, &self.alpha, &self.adv, &mut self.g);
        black_box(&self.g);
    }
}

fn bench_soap_backward(c: &mut Criterion) {
    let mut streams: Vec<Stream> = (0..N_ENVS as u64).map(Stream::random).collect();
    let units = [
        ("option_steps", (N_ENVS * N_STEPS * N_OPTIONS) as u64),
        ("env_steps", (N_ENVS * N_STEPS) as u64),
    ];
    for (unit, elements) in units {
        let mut group = c.benchmark_group(format!("soap_backward_f32_n4_8x2048/{unit}"));
        group.throughput(Throughput::Elements(elements));
        group.bench_function("soap_gae+goa", |b| {
            b.iter(|| streams.iter_mut().for_each(Stream::backward))
        });
        group.finish();
    }
}

/// The benchmarks, with the command line's Criterion settings.
fn benches() {
    let mut criterion = Criterion::default().configure_from_args();
    bench_soap_backward(&mut criterion);
}
/// Runs the benchmark group (what `criterion_main!` would generate, with a doc comment).
fn main() {
    benches();
    criterion::Criterion::default().configure_from_args().final_summary();
}
