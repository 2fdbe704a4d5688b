//! candle's GEMM thread count (RAYON_NUM_THREADS, which the learner raises on Atari) does not
//! change a result's bits: the NatureCNN's features and every parameter gradient on a minibatch
//! of frames are equal, bit for bit, with one GEMM thread and with two. The products split
//! their output blocks over the threads and keep each dot product's order, which is what lets a
//! thread count be a speed setting only.
use candle_core::{DType, Device, Module, Tensor};
use candle_nn::VarMap;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use soap_common::model::init::ParamFactory;
use soap_common::model::nature_cnn::NatureCnn;

const BATCH: usize = 32;
const SHAPE: [usize; 3] = [4, 84, 84];

/// Seeded random frames, whole values 0..=255 as f32.
fn frames() -> Tensor {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let len = BATCH * SHAPE.iter().product::<usize>();
    let data: Vec<f32> = (0..len).map(|_| f32::from(rng.random::<u8>())).collect();
    Tensor::from_vec(data, (BATCH, len / BATCH), &Device::Cpu).unwrap()
}

/// The features' bits and each parameter gradient's bits (by name), with `threads` GEMM threads.
fn run(varmap: &VarMap, net: &NatureCnn, threads: usize) -> (Vec<u32>, Vec<(String, Vec<u32>)>) {
    // SAFETY: this test binary's one test is the only thread touching the environment.
    std::env::set_var("RAYON_NUM_THREADS", threads.to_string());
    let features = net.forward(&frames()).unwrap();
    let loss = features.sqr().unwrap().sum_all().unwrap();
    let grads = loss.backward().unwrap();
    let bits = |t: &Tensor| -> Vec<u32> {
        t.flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
            .iter()
            .map(|x| x.to_bits())
            .collect()
    };
    let data = varmap.data().lock().unwrap();
    let mut names: Vec<_> = data.keys().cloned().collect();
    names.sort();
    let per_param = names
        .into_iter()
        .map(|name| {
            let g = grads
                .get(data[&name].as_tensor())
                .expect("every parameter has a gradient");
            let b = bits(g);
            (name, b)
        })
        .collect();
    (bits(&features), per_param)
}

#[test]
fn nature_cnn_bits_do_not_depend_on_the_gemm_thread_count() {
    // rayon's global pool takes its size from the variable when first used: two threads, so the
    // two-thread products below really run on two.
    std::env::set_var("RAYON_NUM_THREADS", "2");
    assert_eq!(rayon::current_num_threads(), 2);
    let varmap = VarMap::new();
    let factory = ParamFactory::new(&varmap, 1, DType::F32, &Device::Cpu);
    let net = NatureCnn::new(&factory, &factory.var_builder(), SHAPE).unwrap();
    let (f1, g1) = run(&varmap, &net, 1);
    let (f2, g2) = run(&varmap, &net, 2);
    assert!(f1 == f2, "the features differ between one GEMM thread and two");
    assert_eq!(
        g1.len(),
        8,
        "three convolutions and the linear layer, weight and bias each"
    );
    for ((name, a), (_, b)) in g1.iter().zip(&g2) {
        assert!(a == b, "the gradient of {name} differs between one GEMM thread and two");
    }
}
