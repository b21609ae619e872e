//! Compiles `proto/*.proto` with protox (pure Rust), so building needs no `protoc`, and writes
//! their descriptors (without comments) for the schemas embedded in recordings.

use prost::Message;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protos = ["proto/omicam.proto", "proto/robot_link.proto", "proto/foxglove/CompressedImage.proto"];
    for p in protos {
        println!("cargo:rerun-if-changed={p}");
    }
    let descriptors = protox::compile(protos, ["proto"])?;
    let mut bare = descriptors.clone();
    for file in &mut bare.file {
        file.source_code_info = None;
    }
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(out.join("descriptors.bin"), bare.encode_to_vec())?;
    prost_build::Config::new().bytes([".omicam.v1.Frame.jpeg", ".omicam.v1.Mask.zlib"]).compile_fds(descriptors)?;
    Ok(())
}
