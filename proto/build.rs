//! Generates the Rust types and gRPC stubs from proto/glidepath.proto with a vendored
//! protoc, so no system package is needed.

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // SAFETY: build scripts are single-threaded; nothing else reads the environment here.
    if std::env::var_os("PROTOC").is_none() {
        unsafe { std::env::set_var("PROTOC", protoc_bin_vendored::protoc_bin_path()?) };
    }
    println!("cargo:rerun-if-changed=proto/glidepath.proto");
    tonic_prost_build::configure().compile_protos(&["proto/glidepath.proto"], &["proto"])?;
    Ok(())
}
