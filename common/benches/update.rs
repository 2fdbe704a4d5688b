//! The learner's minibatch step and what bounds it (ARCHITECTURE.md, "The fast learner") on the corridor,
//! CartPole and HalfCheetah-v5 nets (the latter with the default 64×64 tanh trunks and with
//! rl-zoo's 256×256 ReLU ones), and one batch-1 actor step of the f32 inference mirror
//! (act_step + transition_after_act).
//!
//! - `peak/fma_f32_avx2`: this core's f32 FMA peak (independent 8-wide FMA chains; AVX2 is the
//!   widest the stable `gemm` kernels use), and `gemm/MxKxN`: a GEMM at the update's shapes.
//! - `soap_update/NET/{candle,fast_t1,fast_t2}`: one SOAP minibatch step (forward, loss,
//!   backward, clip 0.5, Adam) by candle autograd and by the fast path on 1 and 2 threads, on
//!   the corridor net (batch 64), CartPole's settings (batch 256) and the HalfCheetah net (batch 64).
//!
//! Throughput is in FLOPs, so criterion's `elem/s` reads as FLOP/s: 2 per multiply-add of the
//! forward and 4 of the backward (dX and dW), i.e. 6 × multiply-adds × batch per step.
//! Run single-threaded for candle's sake: `RAYON_NUM_THREADS=1 cargo bench -p soap-common --bench update`.
use std::hint::black_box;

use criterion::{Criterion, Throughput};
use soap_common::algo::soap::soap_loss;
use soap_common::candle_nn::VarMap;
use soap_common::config::Algo;
use soap_common::fast::synthetic::behaviour_minibatch;
use soap_common::fast::{FastTrainer, FlatBatch};
use soap_common::layers::gemm::{matmul, View, ViewMut};
use soap_common::loss::LossCoefs;
use soap_common::model::activation::Activation;
use soap_common::model::{ActOut, InferenceNet, OptionPolicy, PolicySpec};
use soap_common::optim::{clip_grad_norm, Adam, AdamConfig, FlatParams, NormSum};
use soap_envs::Space;

const N_OPTIONS: usize = 4;
const MAX_GRAD_NORM: f64 = 0.5;

fn corridor_spec() -> PolicySpec {
    PolicySpec::new(N_OPTIONS, Space::Discrete(5), Space::Discrete(2))
}

/// HalfCheetah-v5's spaces (17-dim observations, 6 torques) with the given trunks.
fn cheetah_spec(widths: usize, activation: Activation) -> PolicySpec {
    let mut spec = PolicySpec::new(N_OPTIONS, boxed(17), boxed(6));
    spec.pi_hidden = vec![widths, widths];
    spec.vf_hidden = vec![widths, widths];
    spec.transition_hidden = vec![widths, widths];
    spec.activation = activation;
    spec.ortho_init = activation == Activation::Tanh;
    spec
}

fn boxed(d: usize) -> Space {
    Space::Box {
        low: vec![-1.0; d],
        high: vec![1.0; d],
    }
}

/// FMA chains: 12 independent 8-wide accumulators (latency 4 × 2 ports needs ≥ 8).
const CHAINS: usize = 96;
const FMA_ITERS: usize = 100_000;

/// `CHAINS` independent FMA chains, `FMA_ITERS` times: compiled with AVX2/FMA by `pulp`.
struct FmaPeak<'a>(&'a mut [f32; CHAINS], f32, f32);

impl pulp::WithSimd for FmaPeak<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let (x, y) = (self.1, self.2);
        let mut acc = *self.0;
        for _ in 0..FMA_ITERS {
            for a in acc.iter_mut() {
                *a = a.mul_add(x, y);
            }
        }
        *self.0 = acc;
    }
}

fn fma_kernel(acc: &mut [f32; CHAINS], x: f32, y: f32) {
    pulp::Arch::new().dispatch(FmaPeak(acc, x, y))
}

fn bench_peak(c: &mut Criterion) {
    let mut group = c.benchmark_group("peak");
    group.throughput(Throughput::Elements((2 * CHAINS * FMA_ITERS) as u64));
    group.bench_function("fma_f32_avx2", |b| {
        let mut acc = [1.0f32; CHAINS];
        b.iter(|| {
            fma_kernel(&mut acc, black_box(0.999_999), black_box(1e-7));
            black_box(acc[0])
        })
    });
    group.finish();
    let mut group = c.benchmark_group("gemm");
    for (m, k, n) in [(64, 64, 64), (256, 64, 64), (64, 194, 128), (32, 64, 64)] {
        let a = vec![0.5f32; m * k];
        let w = vec![0.25f32; k * n];
        let mut out = vec![0.0f32; m * n];
        group.throughput(Throughput::Elements((2 * m * k * n) as u64));
        group.bench_function(format!("{m}x{k}x{n}"), |b| {
            b.iter(|| {
                matmul(
                    ViewMut::new(&mut out, m, n),
                    View::new(&a, m, k),
                    View::new(&w, k, n),
                    false,
                );
                black_box(out[0])
            })
        });
    }
    group.finish();
}

fn bench_update(c: &mut Criterion) {
    let nets = [
        ("corridor_b64", corridor_spec(), 64),
        (
            "cartpole_b256",
            PolicySpec::new(N_OPTIONS, boxed(4), Space::Discrete(2)),
            256,
        ),
        ("halfcheetah_b64", cheetah_spec(64, Activation::Tanh), 64),
        ("halfcheetah_256_relu_b64", cheetah_spec(256, Activation::Relu), 64),
    ];
    let coefs = LossCoefs::default();
    let mut group = c.benchmark_group("soap_update");
    for (name, spec, batch) in nets {
        let varmap = VarMap::new();
        let model = OptionPolicy::new(&spec, &varmap, 0).unwrap();
        let mb = behaviour_minibatch(&model, Algo::Soap, batch, 1).unwrap();
        let flat = FlatBatch::from_minibatch(&mb).unwrap();
        let mut params = FlatParams::new(&varmap).unwrap();
        let mut adam = Adam::new(&params, AdamConfig::default());
        let macs = FastTrainer::new(&spec, &params, 1)
            .unwrap()
            .plan()
            .macs_per_sample(true);
        group.throughput(Throughput::Elements((6 * macs * batch) as u64));
        group.bench_function(format!("{name}/candle"), |b| {
            b.iter(|| {
                let out = soap_loss(&model, &mb, &coefs).unwrap();
                let store = out.loss.backward().unwrap();
                let (mut grads, mut active) = (Vec::new(), Vec::new());
                params.gather_grads(&store, &mut grads, &mut active).unwrap();
                let norm = clip_grad_norm(&mut grads, &active, MAX_GRAD_NORM, NormSum::Sequential);
                adam.step(&mut params.values, &grads, &active);
                params.push().unwrap();
                black_box(norm)
            })
        });
        for threads in [1, 2] {
            let mut fast = FastTrainer::new(&spec, &params, threads).unwrap();
            group.bench_function(format!("{name}/fast_t{threads}"), |b| {
                b.iter(|| {
                    let out = fast.loss_and_grad(&params.values, Algo::Soap, &flat, &coefs).unwrap();
                    let norm = fast.clip(MAX_GRAD_NORM);
                    adam.step(&mut params.values, fast.grads(), fast.active());
                    black_box((out.loss, norm))
                })
            });
        }
    }
    group.finish();
}

fn bench_act(c: &mut Criterion) {
    let spec = corridor_spec();
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 0).unwrap();
    let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();
    let mut out = ActOut::default();
    let mut psi = vec![0.0f32; N_OPTIONS * N_OPTIONS];
    let mut obs = 0.0f32;
    let mut group = c.benchmark_group("inference");
    group.throughput(Throughput::Elements(1));
    group.bench_function("act_and_transition_batch1", |b| {
        b.iter(|| {
            obs = (obs + 1.0) % 5.0;
            net.act_step(black_box(&[obs]), &mut out).unwrap();
            net.transition_after_act(&out, black_box(&[1.0]), &mut psi).unwrap();
            black_box(psi[0])
        })
    });
    group.bench_function("act_and_transition_step_batch1", |b| {
        b.iter(|| {
            obs = (obs + 1.0) % 5.0;
            net.act_step(black_box(&[obs]), &mut out).unwrap();
            net.transition_step(black_box(&[obs]), black_box(&[1.0]), &mut psi)
                .unwrap();
            black_box(psi[0])
        })
    });
    group.finish();
}

/// The benchmarks, with the command line's Criterion settings.
fn benches() {
    let mut criterion = Criterion::default().configure_from_args();
    bench_peak(&mut criterion);
    bench_update(&mut criterion);
    bench_act(&mut criterion);
}
/// Runs the benchmark group (what `criterion_main!` would generate, with a doc comment).
fn main() {
    benches();
    criterion::Criterion::default().configure_from_args().final_summary();
}
