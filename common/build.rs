//! Build script shared by every package that links MuJoCo into a binary or test (common,
//! learner, actor, tests point their `build` key here; proto's build script calls it).
//!
//! mujoco-rs links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR` but adds no run-time search
//! path, so binaries would need `LD_LIBRARY_PATH`. With the `mujoco` feature on, this adds an
//! rpath to that directory to the package's binaries, tests and benches. A link argument
//! from a build script (unlike `RUSTFLAGS`) leaves the rest of the build cache valid.
pub fn main() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    // Baked in as the default MuJoCo assets dir (common reads it with `option_env!`).
    println!("cargo::rerun-if-env-changed=SOAP_MUJOCO_ASSETS");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
