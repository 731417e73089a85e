//! The end-to-end test binaries link kite-core and so MuJoCo: bake the same
//! rpath as kite-core/build.rs.

include!("../kite-core/build_mujoco.rs");

fn main() {
    bake_mujoco_rpath();
}
