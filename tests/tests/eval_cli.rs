//! `kite eval` end to end on a tiny latent space: the ceiling ladder's rungs on a
//! self cell (two held-out cube picks of the scripted Robotiq), the ladder table,
//! and the refusals (a rung on a cross-body cell, the press on a checkpoint whose
//! anchors are not the contacts).

use std::path::Path;
use std::process::{Command, Output};

use kite_tests::{kite_bin, root, stderr, stdout};

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(kite_bin())
        .args(args)
        .env("KITE_CACHE_DIR", dir.join("cache"))
        .env("KITE_REGISTRY", dir.join("registry.json"))
        .current_dir(root())
        .output()
        .unwrap()
}

fn cell(out: &Path, mode: &str) -> serde_json::Value {
    let p = out.join(mode).join("cube_pick_robotiq_2f85_robotiq_2f85.json");
    serde_json::from_str(&std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))).unwrap()
}

fn successes(v: &serde_json::Value) -> usize {
    v["episodes"].as_array().unwrap().iter().filter(|e| e["success"].as_bool().unwrap()).count()
}

#[test]
fn the_ladder_replays_the_source_and_lands_its_labelled_points() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let latent = d.join("latent");
    let o = run(d, &["train-latent", "--recipe", "recipes/tiny.yaml", "-o", latent.to_str().unwrap(), "--no-eval"]);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let ck = latent.join("checkpoint");
    let out = d.join("eval");
    let common = ["--task", "cube_pick", "--source", "robotiq_2f85", "--episodes", "2", "--latent", ck.to_str().unwrap(), "--out", out.to_str().unwrap()];

    // The source's own commanded trajectory, replayed on itself, picks the cube (the
    // scripted Robotiq succeeds on every held-out scene).
    let mut args = vec!["eval", "--mode", "replay-commanded", "--target", "robotiq_2f85", "--press-mm", "0"];
    args.extend(common);
    let o = run(d, &args);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let c = cell(&out, "replay-commanded");
    assert_eq!(c["episodes"].as_array().unwrap().len(), 2);
    assert_eq!(successes(&c), 2, "{}", stdout(&o));
    assert_eq!(c["press"]["depth_m"].as_f64(), Some(0.0));

    // Labelled IK lands the labels' own points: the error to them is the error to the
    // requested contacts' own points, and it is small (the IK converges on reachable targets).
    let mut args = vec!["eval", "--mode", "labelled-ik", "--target", "robotiq_2f85", "--press-mm", "5"];
    args.extend(common);
    let o = run(d, &args);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let c = cell(&out, "labelled-ik");
    let own = c["episodes"][0]["decoder_labelled_mm"].as_f64().expect("self cells report the error to the labelled points");
    assert!(own < 5.0, "labelled IK left its own points {own:.2} mm from the requested contacts");
    assert!((c["press"]["depth_m"].as_f64().unwrap() - 0.005).abs() < 1e-12, "the cell records its press");
    assert!(std::fs::read_to_string(out.join("labelled-ik").join("cube_pick_robotiq_2f85_robotiq_2f85.md")).unwrap().contains("to the labelled point"));

    // Sticking to the first landed body points needs a landing radius; the cell records both.
    let mut args = vec!["eval", "--mode", "labelled-ik", "--target", "robotiq_2f85", "--stick"];
    args.extend(common);
    let o = run(d, &args);
    assert!(!o.status.success() && stderr(&o).contains("--land-mm"), "{}", stderr(&o));
    let mut args = vec!["eval", "--mode", "labelled-ik", "--target", "robotiq_2f85", "--land-mm", "20", "--stick"];
    args.extend(common);
    let o = run(d, &args);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let c = cell(&out, "labelled-ik");
    assert_eq!(c["press"]["stick"].as_bool(), Some(true), "{}", c["press"]);
    assert!((c["press"]["land_m"].as_f64().unwrap() - 0.02).abs() < 1e-12);
    assert_eq!(successes(&c), 2, "the labels' own points, landed and kept, pick the cube: {}", stdout(&o));

    // A rung on a cross-body cell is refused before anything runs.
    let mut args = vec!["eval", "--mode", "replay-measured", "--target", "barrett"];
    args.extend(common);
    let o = run(d, &args);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("self cells only"), "{}", stderr(&o));

    // The tiny recipe's psi blends the contacts into its anchors: the press cannot read them.
    let mut args = vec!["eval", "--mode", "oracle", "--target", "robotiq_2f85", "--press-mm", "5"];
    args.extend(common);
    let o = run(d, &args);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--press-mm 0"), "{}", stderr(&o));
    let o = run(d, &["eval", "--mode", "oracle", "--task", "cube_pick", "--source", "robotiq_2f85", "--target", "robotiq_2f85", "--press-mm=-1"]);
    assert!(!o.status.success() && stderr(&o).contains("press depth"), "{}", stderr(&o));

    // One cube cell of two episodes on the tiny checkpoint, into `into`.
    let cube_cell = |mode: &str, target: &str, into: &Path| {
        run(
            d,
            &[
                "eval",
                "--mode",
                mode,
                "--task",
                "cube_pick",
                "--source",
                "robotiq_2f85",
                "--target",
                target,
                "--episodes",
                "2",
                "--latent",
                ck.to_str().unwrap(),
                "--out",
                into.to_str().unwrap(),
            ],
        )
    };

    // A body the tasks do not list, named by its path: checked before any work
    // (no demonstration recorded), and refused with what to do (it is not in the
    // checkpoint's family).
    let hand = d.join("hands").join("vendor_hand.yaml");
    std::fs::create_dir_all(hand.parent().unwrap()).unwrap();
    std::fs::write(&hand, format!("name: vendor_hand\nkind: urdf\nurdf:\n  path: {}\n", root().join("embodiments/models/allegro/allegro.urdf").display()))
        .unwrap();
    let fresh = d.join("eval-new");
    let o = cube_cell("oracle", hand.to_str().unwrap(), &fresh);
    assert_eq!(o.status.code(), Some(2), "{}", stdout(&o));
    let e = stderr(&o);
    assert!(e.contains("body `vendor_hand` is not in this checkpoint's family") && e.contains("kite onboard") && e.contains("vendor_hand.yaml"), "{e}");
    assert!(!fresh.join("demos").exists(), "nothing is recorded before the check");
    // By name alone it is unknown until the registry of onboarded bodies names its YAML.
    let o = cube_cell("oracle", "vendor_hand", &fresh);
    assert!(stderr(&o).contains("no body `vendor_hand`") && stderr(&o).contains("--target path/to/vendor_hand.yaml"), "{}", stderr(&o));
    let entry = serde_json::json!({"format": 1, "bodies": {"vendor_hand": {"yaml": hand, "content_hash": "-", "checkpoint": ck, "family": ["robotiq_2f85", "barrett"], "plugin": d.join("none.so"), "report": d.join("none.json")}}});
    std::fs::write(d.join("registry.json"), entry.to_string()).unwrap();
    let o = cube_cell("oracle", "vendor_hand", &fresh);
    assert!(stderr(&o).contains("body `vendor_hand` is not in this checkpoint's family"), "the registry's YAML was found: {}", stderr(&o));

    // The output folder is one run's: a busy one and someone else's are refused before any work.
    let held = kite_core::io::DirLock::acquire(&out).unwrap();
    let o = cube_cell("replay-commanded", "robotiq_2f85", &out);
    assert!(stderr(&o).contains("in use by process") && stderr(&o).contains(&format!("process {}", std::process::id())), "{}", stderr(&o));
    drop(held);
    let foreign = d.join("photos");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("holiday.jpg"), b"not an evaluation").unwrap();
    let o = cube_cell("replay-commanded", "robotiq_2f85", &foreign);
    assert!(stderr(&o).contains("not a `kite eval` output folder") && stderr(&o).contains("holiday.jpg"), "{}", stderr(&o));
    assert_eq!(std::fs::read_dir(&foreign).unwrap().count(), 1, "nothing written into it");
    assert!(out.join(kite_core::eval::OUTPUT_MARKER).exists(), "an evaluation's folder is marked");

    // The ladder of the cell: every rung (no policy: full is skipped) in one table.
    let policies = d.join("no-policies");
    let mut args = vec!["eval", "--ladder", "--target", "robotiq_2f85", "--press-mm", "0", "--reuse", "--policy-root", policies.to_str().unwrap()];
    args.extend(common);
    let o = run(d, &args);
    assert!(o.status.success(), "{}\n{}", stdout(&o), stderr(&o));
    let s = stdout(&o);
    for rung in ["replay-commanded", "replay-measured", "labelled-ik", "oracle"] {
        assert!(s.contains(&format!("| {rung} |")), "{rung} missing: {s}");
    }
    assert!(s.contains("full: skipped"), "{s}");
    for ext in ["md", "csv", "png"] {
        assert!(out.join("ladder").join(format!("cube_pick_robotiq_2f85_robotiq_2f85.{ext}")).exists(), "{ext}");
    }
}
