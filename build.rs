//! Records the git revision the daemon is built from, for recordings, and
//! compiles `proto/` into the descriptor set of the recordings' protobuf
//! schemas (with `protox`: no system `protoc`).
fn main() {
    let rev = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "unknown".to_string());
    let dirty = std::process::Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=no"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .is_some_and(|o| !o.stdout.is_empty());
    println!(
        "cargo:rustc-env=KNEERIG_GIT_REVISION={rev}{}",
        if dirty { "-dirty" } else { "" }
    );
    if std::path::Path::new(".git/HEAD").exists() {
        println!("cargo:rerun-if-changed=.git/HEAD");
        println!("cargo:rerun-if-changed=.git/index");
    }
    println!("cargo:rerun-if-changed=build.rs");
    proto_descriptor_set();
}

/// `proto/**/*.proto`, imports included, as one `FileDescriptorSet` in
/// `$OUT_DIR/recording.fds`.
fn proto_descriptor_set() {
    let files = ["proto/kneerig/recording.proto", "proto/foxglove/FrameTransform.proto"];
    println!("cargo:rerun-if-changed=proto");
    let bytes = protox::Compiler::new(["proto"])
        .and_then(|mut c| {
            c.include_imports(true).include_source_info(false);
            c.open_files(files)?;
            Ok(c.encode_file_descriptor_set())
        })
        .unwrap_or_else(|e| panic!("compiling {files:?}: {e:?}"));
    let out = std::path::Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("recording.fds");
    std::fs::write(&out, bytes).unwrap_or_else(|e| panic!("writing {}: {e}", out.display()));
}
