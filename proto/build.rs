//! Compiles `twill/v1/*.proto` with protox (a pure-Rust protobuf compiler, so
//! no system `protoc`) and generates the prost types.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let protos = ["twill/v1/twill.proto"];
    for p in &protos {
        println!("cargo:rerun-if-changed={p}");
    }
    let descriptors = protox::compile(protos, ["."])?;
    prost_build::Config::new().compile_fds(descriptors)?;
    Ok(())
}
