//! Build script shared by every package that links MuJoCo into a binary or test (envs, common,
//! learner, actor, tests point their `build` key here; proto's build script calls it).
//!
//! mujoco-rs links `libmujoco.so` from `MUJOCO_DYNAMIC_LINK_DIR` but adds no run-time search
//! path, so binaries would need `LD_LIBRARY_PATH`. With the `mujoco` feature on, this adds an
//! rpath to that directory to the package's binaries, tests and benches. A link argument
//! from a build script (unlike `RUSTFLAGS`) leaves the rest of the build cache valid.
//!
//! With the `gym` feature (the gymnasium bridge), pyo3 links the libpython of `PYO3_PYTHON`
//! (else `python3` on PATH) without a run-time search path either; this adds an rpath to that
//! interpreter's `LIBDIR` the same way.
/// Emits the rpath and rerun lines described above.
pub fn main() {
    println!("cargo::rerun-if-env-changed=PYO3_PYTHON");
    // Baked in as the default venv of the bridge (the envs read it with `option_env!`).
    println!("cargo::rerun-if-env-changed=SOAP_GYM_VENV");
    if std::env::var_os("CARGO_FEATURE_GYM").is_some() {
        if let Some(dir) = python_libdir() {
            println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
        }
    }
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    // Baked in as the default MuJoCo assets dir (the envs read it with `option_env!`).
    println!("cargo::rerun-if-env-changed=SOAP_MUJOCO_ASSETS");
    if std::env::var_os("CARGO_FEATURE_MUJOCO").is_none() {
        return;
    }
    if let Ok(dir) = std::env::var("MUJOCO_DYNAMIC_LINK_DIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}

/// `sysconfig.get_config_var("LIBDIR")` of the interpreter pyo3 builds against.
fn python_libdir() -> Option<String> {
    let python = std::env::var("PYO3_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let out = std::process::Command::new(python)
        .args([
            "-c",
            "import sysconfig; print(sysconfig.get_config_var('LIBDIR') or '')",
        ])
        .output()
        .ok()?;
    let dir = String::from_utf8(out.stdout).ok()?.trim().to_owned();
    (out.status.success() && !dir.is_empty()).then_some(dir)
}
