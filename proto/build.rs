//! Compiles `twill/v1/*.proto` with protox (a pure-Rust protobuf compiler, so
//! no system `protoc`) and generates the prost types.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protos = ["twill/v1/twill.proto"];
    for p in &protos {
        println!("cargo:rerun-if-changed={p}");
    }
    let descriptors = protox::compile(protos, ["."])?;
    let bytes = prost::Message::encode_to_vec(&descriptors);
    prost_build::Config::new().compile_fds(descriptors)?;
    // serde impls in the proto3 JSON mapping (lowerCamelCase or proto field
    // names, enum values by name), compiled in with feature `json`.
    let out = std::path::PathBuf::from(std::env::var("OUT_DIR")?);
    pbjson_build::Builder::new()
        .register_descriptors(&bytes)?
        .out_dir(&out)
        .build(&[".twill"])?;
    Ok(())
}
