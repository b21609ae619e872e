//! Compiles `proto/*.proto` with protox (pure Rust), so building needs no `protoc`.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protos = ["proto/omicam.proto"];
    for p in protos {
        println!("cargo:rerun-if-changed={p}");
    }
    let descriptors = protox::compile(protos, ["proto"])?;
    prost_build::Config::new().bytes([".omicam.v1.Frame.jpeg", ".omicam.v1.Mask.zlib"]).compile_fds(descriptors)?;
    Ok(())
}
