//! Training smoke tests at the paper's smallest budget: SOAP must solve corridor-l3 in 8k steps.
use soap_tests::{corridor_l3_soap, scratch_dir, summary, train};

fn soap_solves_corridor_l3(seed: u64) {
    let dir = scratch_dir(&format!("smoke-l3-s{seed}"));
    let seed_arg = seed.to_string();
    train(&dir, &corridor_l3_soap(&["--total-steps", "8000", "--seed", &seed_arg]));
    let s = summary(&dir);
    let ret = s["final_return_mean"].as_f64().expect("episodes finished");
    assert!(s["env_steps"].as_u64().unwrap() >= 8000);
    assert!(ret >= 0.9, "seed {seed}: final_return_mean {ret} < 0.9");
    let progress = std::fs::read_to_string(dir.join("progress.csv")).unwrap();
    assert_eq!(progress.lines().count(), 1 + 125, "header + one row per update");
    assert!(dir.join("checkpoint/model.safetensors").exists());
}

#[test]
fn soap_corridor_l3_seed1() {
    soap_solves_corridor_l3(1);
}

#[test]
fn soap_corridor_l3_seed2() {
    soap_solves_corridor_l3(2);
}

#[test]
fn soap_corridor_l3_seed3() {
    soap_solves_corridor_l3(3);
}
