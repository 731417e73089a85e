// Shared by kite-core/build.rs and tests/build.rs (through `include!`), and by
// kite-core/tests/sim_errors.rs (through `#[path]`): finds the MuJoCo C library
// that mujoco-rs links and says how to get it when it is missing.

/// The file mujoco-rs links (`-lmujoco`) from `MUJOCO_DYNAMIC_LINK_DIR`.
#[allow(dead_code)]
pub const MUJOCO_LINK_NAME: &str = "libmujoco.so";
/// The versioned file the binaries load at run time (the SONAME of MuJoCo 3.17.0).
#[allow(dead_code)]
pub const MUJOCO_SONAME: &str = "libmujoco.so.3.17.0";

/// Checks that `dir` (the value of `MUJOCO_DYNAMIC_LINK_DIR`, None when unset)
/// holds the MuJoCo 3.17.0 library; the error says what is missing and the fix.
#[allow(dead_code)]
pub fn check_mujoco_dir(dir: Option<&std::path::Path>) -> Result<std::path::PathBuf, String> {
    const FIX: &str =
        "run `bash scripts/mujoco-lib.sh` from the project root (it puts libmujoco.so.3.17.0 from the PyPI wheel mujoco==3.17.0 into .deps/mujoco/)";
    let dir = dir.ok_or_else(|| {
        format!("MUJOCO_DYNAMIC_LINK_DIR is not set (the project's .cargo/config.toml sets it to .deps/mujoco); build from the project directory, and {FIX}")
    })?;
    for name in [MUJOCO_LINK_NAME, MUJOCO_SONAME] {
        let f = dir.join(name);
        if !f.is_file() {
            return Err(format!("the MuJoCo C library {} is missing; {FIX}", f.display()));
        }
    }
    Ok(dir.to_path_buf())
}

/// Build-script body: check the library, bake its directory into the rpath of
/// this package's binaries and tests, or stop the build with the fix.
#[allow(dead_code)]
fn bake_mujoco_rpath() {
    println!("cargo::rerun-if-env-changed=MUJOCO_DYNAMIC_LINK_DIR");
    let dir = std::env::var_os("MUJOCO_DYNAMIC_LINK_DIR").map(std::path::PathBuf::from);
    match check_mujoco_dir(dir.as_deref()) {
        Ok(d) => {
            println!("cargo::rerun-if-changed={}", d.join(MUJOCO_SONAME).display());
            println!("cargo::rustc-link-arg=-Wl,-rpath,{}", d.display());
        }
        Err(msg) => {
            eprintln!("error: {msg}");
            std::process::exit(1);
        }
    }
}
