//! Compiles `soap.proto` with a vendored protoc, so a fresh machine needs no system protobuf,
//! and keeps the descriptor set for gRPC server reflection. With the `mujoco` feature its tests
//! link libmujoco (through soap-envs), so they get the same rpath as the other crates.
use std::path::PathBuf;

#[path = "../envs/build.rs"]
mod mujoco_rpath;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    mujoco_rpath::main();
    let protoc = protoc_bin_vendored::protoc_bin_path()?;
    std::env::set_var("PROTOC", protoc);
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    tonic_prost_build::configure()
        // `bytes` fields as `Bytes`: a weights message fanned out to every subscriber shares
        // its safetensors buffer instead of copying it per subscriber.
        .bytes(".")
        .file_descriptor_set_path(out.join("soap_descriptor.bin"))
        .compile_protos(&["soap.proto"], &["."])?;
    println!("cargo:rerun-if-changed=soap.proto");
    Ok(())
}
