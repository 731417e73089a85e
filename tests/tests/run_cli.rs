//! `kite run` end to end: a plugin emitted by `kite onboard` (tiny recipe) drives
//! the Robotiq gripper in MuJoCo through the closed loop with the development
//! intent source, recorded to MCAP; wrong bodies, missing intent sources and
//! missing mounting poses are refused with clear messages.

use std::path::Path;
use std::process::Output;

use kite_tests::{stderr, stdout};

fn run(dir: &Path, args: &[&str]) -> Output {
    kite_tests::kite_in(dir, args)
}

#[test]
fn kite_run_drives_mujoco_from_an_onboarded_plugin() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (out, latent) = (d.join("onboard"), d.join("latent"));
    let o = run(
        d,
        &["onboard", "embodiments/robotiq_2f85.yaml", "--recipe", "recipes/tiny.yaml", "-o", out.to_str().unwrap(), "--latent-root", latent.to_str().unwrap()],
    );
    assert!(o.status.success(), "onboard failed: {}\n{}", stdout(&o), stderr(&o));
    let plugin = out.join("kite_decoder_robotiq_2f85.so");
    let p = plugin.to_str().unwrap();
    let mcap = d.join("run.mcap");

    let o = run(
        d,
        &[
            "run",
            "--backend",
            "mujoco",
            "--plugin",
            p,
            "--task",
            "tasks/cube_pick.yaml",
            "--dev-zero-intent",
            "--episodes",
            "2",
            "--max-steps",
            "8",
            "--record",
            mcap.to_str().unwrap(),
        ],
    );
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("episode 0 (seed") && s.contains("episode 1 (seed") && s.contains("8 steps"), "{s}");
    assert!(s.contains("episodes successful"), "{s}");
    let bytes = std::fs::read(&mcap).unwrap();
    assert_eq!(&bytes[..8], b"\x89MCAP0\r\n");
    assert!(String::from_utf8_lossy(&bytes).contains("kite.RuntimeStep"));

    // The plugin decodes for the gripper, not for the Wuji hand.
    let o = run(d, &["run", "--backend", "wuji", "--fake", "--plugin", p, "--task", "tasks/keyboard_press.yaml", "--dev-zero-intent"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("decodes for body `robotiq_2f85`"), "{}", stderr(&o));
    // The plugin's body must be in the task.
    let o = run(d, &["run", "--backend", "mujoco", "--plugin", p, "--dev-zero-intent"]);
    assert!(!o.status.success() && stderr(&o).contains("needs --task"), "{}", stderr(&o));
    // A policy needs the latent checkpoint it belongs to; a missing policy is named.
    let o = run(d, &["run", "--backend", "mujoco", "--plugin", p, "--task", "tasks/cube_pick.yaml", "--policy", "ckpt"]);
    assert!(!o.status.success() && stderr(&o).contains("--latent"), "{}", stderr(&o));
    let o = run(d, &["run", "--backend", "mujoco", "--plugin", p, "--task", "tasks/cube_pick.yaml", "--policy", "no-such-ckpt", "--latent", "no-such-latent"]);
    assert!(!o.status.success() && stderr(&o).contains("no-such-ckpt"), "{}", stderr(&o));
}

#[test]
fn kite_run_refuses_incomplete_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = run(d, &["run", "--backend", "mujoco", "--plugin", "nowhere.so", "--task", "tasks/cube_pick.yaml"]);
    assert!(!o.status.success() && stderr(&o).contains("--policy CHECKPOINT or --intents LABELS"), "{}", stderr(&o));
    let o = run(d, &["run", "--backend", "mujoco", "--plugin", "nowhere.so", "--task", "tasks/cube_pick.yaml", "--dev-zero-intent"]);
    assert!(!o.status.success() && stderr(&o).contains("nowhere.so"), "{}", stderr(&o));
    let o = run(d, &["run", "--backend", "mujoco", "--plugin", "x.so", "--policy", "a", "--intents", "b"]);
    assert!(!o.status.success() && stderr(&o).contains("cannot be used with"), "{}", stderr(&o));
    let o = run(d, &["run", "--help"]);
    let h = stdout(&o);
    for opt in [
        "--backend",
        "--plugin",
        "--task",
        "--episodes",
        "--seed",
        "--record",
        "--fake",
        "--serial",
        "--policy",
        "--latent",
        "--intents",
        "--decoder-iterations",
        "--calibration",
        "--cloud",
    ] {
        assert!(h.contains(opt), "{opt} missing from `kite run --help`");
    }
    assert!(!h.contains("dev-zero-intent"), "the development source stays hidden");
}
