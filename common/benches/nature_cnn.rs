//! NatureCNN forward + backward on one Atari minibatch (256 × 4×84×84, the paper's batch size):
//! ours (`soap_common::model::nature_cnn`, gather + GEMM, ARCHITECTURE.md, "Atari and the NatureCNN") against the same
//! network built from candle's own `conv2d`, whose backward also runs `conv_transpose2d` for the
//! input gradient. Both are measured in the same run; the ratio is what to read (samples/s on
//! one machine say little about another).
//!
//! `nature_cnn_soap_step_256` times the fast path's SOAP minibatch step on the same net,
//! `nature_cnn_act` the acting forward pass of a PPO CnnPolicy on a few envs' frame stacks.
//!
//! `RAYON_NUM_THREADS` sets candle's GEMM threads (the Makefile exports 1); run e.g.
//! `RAYON_NUM_THREADS=2 cargo bench -p soap-common --bench nature_cnn`.
use std::hint::black_box;

use candle_core::{DType, Device, Module, Tensor, Var};
use candle_nn::VarMap;
use criterion::{Criterion, Throughput};
use soap_common::config::Algo;
use soap_common::fast::synthetic::behaviour_minibatch;
use soap_common::fast::{FastTrainer, FlatBatch};
use soap_common::loss::LossCoefs;
use soap_common::model::init::ParamFactory;
use soap_common::model::nature_cnn::{CnnLayout, NatureCnn, FEATURES};
use soap_common::model::{ActOut, Features, InferenceNet, OptionPolicy, PolicySpec};
use soap_common::optim::FlatParams;
use soap_envs::Space;

const BATCH: usize = 256;
const SHAPE: [usize; 3] = [4, 84, 84];

/// Random frames, values 0..=255 as f32.
fn frames() -> Tensor {
    let per: usize = SHAPE.iter().product();
    let data: Vec<f32> = (0..BATCH * per)
        .map(|i| ((i * 2_654_435_761) >> 13 & 255) as f32)
        .collect();
    Tensor::from_vec(data, (BATCH, per), &Device::Cpu).unwrap()
}

/// The same weights as candle `conv2d` kernels (out, in, k, k) and the linear layer.
struct CandleConvNet {
    kernels: Vec<(Var, Var, usize)>,
    linear: (Var, Var),
}

impl CandleConvNet {
    fn from(varmap: &VarMap) -> Self {
        let data = varmap.data().lock().unwrap();
        let layout = CnnLayout::nature(SHAPE).unwrap();
        let kernels = layout
            .convs
            .iter()
            .map(|conv| {
                let g = conv.geometry;
                let w = data[&conv.weight()]
                    .as_tensor()
                    .reshape((g.out_channels, g.input[0], g.kernel, g.kernel))
                    .unwrap();
                (
                    Var::from_tensor(&w).unwrap(),
                    Var::from_tensor(data[&conv.bias()].as_tensor()).unwrap(),
                    g.stride,
                )
            })
            .collect();
        let linear = (
            Var::from_tensor(data[&format!("{FEATURES}.linear.weight")].as_tensor()).unwrap(),
            Var::from_tensor(data[&format!("{FEATURES}.linear.bias")].as_tensor()).unwrap(),
        );
        Self { kernels, linear }
    }

    fn forward(&self, obs: &Tensor) -> candle_core::Result<Tensor> {
        let [c, h, w] = SHAPE;
        let mut x = obs.affine(1.0 / 255.0, 0.0)?.reshape((BATCH, c, h, w))?;
        for (kernel, bias, stride) in &self.kernels {
            x = x
                .conv2d(kernel.as_tensor(), 0, *stride, 1, 1)?
                .broadcast_add(&bias.as_tensor().reshape((1, (), 1, 1))?)?
                .relu()?;
        }
        let x = x.flatten_from(1)?;
        candle_nn::Linear::new(
            self.linear.0.as_tensor().clone(),
            Some(self.linear.1.as_tensor().clone()),
        )
        .forward(&x)?
        .relu()
    }
}

fn bench(c: &mut Criterion) {
    let varmap = VarMap::new();
    let factory = ParamFactory::new(&varmap, 1, DType::F32, &Device::Cpu);
    let ours = NatureCnn::new(&factory, &factory.var_builder(), SHAPE).unwrap();
    let theirs = CandleConvNet::from(&varmap);
    let obs = frames();
    // Both nets compute the same features (up to summation order).
    let (a, b) = (ours.forward(&obs).unwrap(), theirs.forward(&obs).unwrap());
    let diff = (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap();
    assert!(diff < 1e-3, "the two nets disagree by {diff}");

    let mut group = c.benchmark_group("nature_cnn_fwd_bwd_256");
    group.sample_size(10);
    group.throughput(Throughput::Elements(BATCH as u64));
    group.bench_function("gather_gemm", |bch| {
        bch.iter(|| black_box(ours.forward(&obs).unwrap().sum_all().unwrap().backward().unwrap()))
    });
    group.bench_function("candle_conv2d", |bch| {
        bch.iter(|| black_box(theirs.forward(&obs).unwrap().sum_all().unwrap().backward().unwrap()))
    });
    group.finish();

    let mut group = c.benchmark_group("nature_cnn_forward_8");
    group.throughput(Throughput::Elements(8));
    let obs8 = obs.narrow(0, 0, 8).unwrap();
    group.bench_function("gather_gemm", |bch| {
        bch.iter(|| black_box(ours.forward(&obs8).unwrap()))
    });
    group.finish();
}

/// One SOAP minibatch step of the fast path on a CnnPolicy (4 options, 4 actions, the paper's
/// Atari net): forward, loss and backward of 256 frame stacks on 1 and 2 threads. Throughput is
/// in FLOPs (2 per multiply-add: the forward, every layer's dW and every dX but the frames'), to
/// read against `peak/fma_f32_avx2` of the `update` bench (one core's FMA peak).
fn bench_fast(c: &mut Criterion) {
    let spec = cnn_spec(4);
    let varmap = VarMap::new();
    let model = OptionPolicy::new(&spec, &varmap, 1).unwrap();
    let mb = FlatBatch::from_minibatch(&behaviour_minibatch(&model, Algo::Soap, BATCH, 2).unwrap()).unwrap();
    let params = FlatParams::new(&varmap).unwrap();
    let first = CnnLayout::nature(SHAPE).unwrap().convs[0].geometry;
    let (h, w) = first.out_hw();
    let frames_dx = first.out_channels * h * w * first.patch_len();
    let mut group = c.benchmark_group("nature_cnn_soap_step_256");
    group.sample_size(10);
    for threads in [1, 2] {
        let mut fast = FastTrainer::new(&spec, &params, threads).unwrap();
        let macs = fast.plan().macs_per_sample(true);
        group.throughput(Throughput::Elements((2 * (3 * macs - frames_dx) * BATCH) as u64));
        group.bench_function(format!("fast_t{threads}"), |bch| {
            bch.iter(|| black_box(fast.loss_and_grad(&params.values, Algo::Soap, &mb, &COEFS).unwrap()))
        });
    }
    group.finish();
}

/// The acting forward pass of a NatureCNN PPO policy (`InferenceNet::act_step`, what every
/// env step costs the actor) on batches of 1, 4 and 8 frame stacks, on the calling thread and
/// rayon's pool (`RAYON_NUM_THREADS`).
fn bench_acting(c: &mut Criterion) {
    let spec = cnn_spec(1);
    let varmap = VarMap::new();
    OptionPolicy::new(&spec, &varmap, 1).unwrap();
    let net = InferenceNet::from_varmap(&spec, &varmap).unwrap();
    let obs = frames().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let raw: usize = SHAPE.iter().product();
    let mut out = ActOut::default();
    let mut group = c.benchmark_group("nature_cnn_act");
    for batch in [1, 4, 8] {
        group.throughput(Throughput::Elements(batch as u64));
        group.bench_function(format!("batch_{batch}"), |bch| {
            bch.iter(|| {
                net.act_step(&obs[..batch * raw], &mut out).unwrap();
                black_box(&out);
            })
        });
    }
    group.finish();
}

/// A CnnPolicy spec over Atari frame stacks with `n` options and 4 actions (`net_arch = []`).
fn cnn_spec(n: usize) -> PolicySpec {
    let mut spec = PolicySpec::new(
        n,
        Space::Box {
            low: vec![0.0; SHAPE.iter().product()],
            high: vec![255.0; SHAPE.iter().product()],
        },
        Space::Discrete(4),
    );
    spec.features = Features::NatureCnn { shape: SHAPE };
    spec.pi_hidden = vec![];
    spec.vf_hidden = vec![];
    spec.transition_hidden = vec![];
    spec
}

const COEFS: LossCoefs = LossCoefs {
    clip_coef: 0.1,
    ent_coef: 0.01,
    vf_coef: 0.5,
    norm_adv: true,
    ppoc_variant: soap_common::loss::PpocVariant::Authors,
    ppoc_baseline: soap_common::loss::PpocBaseline::State,
};

/// The benchmarks, with the command line's Criterion settings.
fn benches() {
    let mut criterion = Criterion::default().configure_from_args();
    bench(&mut criterion);
    bench_fast(&mut criterion);
    bench_acting(&mut criterion);
}
/// Runs the benchmark group (what `criterion_main!` would generate, with a doc comment).
fn main() {
    benches();
    criterion::Criterion::default().configure_from_args().final_summary();
}
