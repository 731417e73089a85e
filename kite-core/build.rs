//! Bakes the MuJoCo library directory (`MUJOCO_DYNAMIC_LINK_DIR`, set to
//! `.deps/mujoco` by `.cargo/config.toml`) into the rpath of the `kite` binary
//! and the tests: mujoco-rs links libmujoco.so but emits no rpath, and without
//! one the binaries fail to start ("libmujoco.so.3.17.0: cannot open shared object file").

include!("build_mujoco.rs");

fn main() {
    bake_mujoco_rpath();
}
