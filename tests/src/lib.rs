//! Helpers for the end-to-end tests in `tests/tests/`: locating the built
//! `kite` binary and the repository root.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ has a parent").to_path_buf()
}

/// The `kite` binary of this build (target/<profile>/kite), built by
/// `cargo test --workspace` (kite-core's integration tests need it) or by
/// `cargo build --bin kite`.
pub fn kite_bin() -> PathBuf {
    if let Ok(p) = std::env::var("KITE_BIN") {
        return PathBuf::from(p);
    }
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>/kite
    let dir = exe.parent().and_then(Path::parent).expect("target/<profile>");
    let bin = dir.join(format!("kite{}", std::env::consts::EXE_SUFFIX));
    assert!(bin.exists(), "{} does not exist: build it with `cargo build --bin kite` (scripts/test does), or set KITE_BIN", bin.display());
    bin
}

/// Runs `kite ARGS` from the repository root.
pub fn kite(args: &[&str]) -> Output {
    Command::new(kite_bin()).args(args).current_dir(root()).output().expect("run kite")
}

/// Runs `kite ARGS` from the repository root with its template cache and its
/// configuration (signing key, trust store) under `dir`, apart from the user's.
pub fn kite_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(kite_bin())
        .args(args)
        .env("KITE_CACHE_DIR", dir.join("cache"))
        .env("KITE_CONFIG_DIR", dir.join("config"))
        .env("KITE_REGISTRY", dir.join("registry.json"))
        .current_dir(root())
        .output()
        .expect("run kite")
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
