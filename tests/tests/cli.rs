//! End-to-end tests of the `kite` CLI, run as a separate process.

use std::io::Read as _;
use std::process::{Command, Stdio};

use kite_core::embodiment::{rotation_to_6d, Embodiment};
use kite_tests::{kite, kite_bin, root, stderr, stdout};

#[test]
fn inspect_wuji_json() {
    let o = kite(&["inspect", "embodiments/wuji.yaml", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["name"], "wuji");
    assert_eq!(v["kind"], "urdf");
    assert_eq!(v["base"], "floating");
    assert_eq!(v["dof"], 29, "9 floating-base values + 20 joints");
    let joints = v["joints"].as_array().unwrap();
    assert_eq!(joints.iter().filter(|j| j["type"] == "revolute").count(), 20);
    assert_eq!(joints.iter().filter(|j| j["type"] == "fixed").count(), 5);
    assert_eq!(v["links"].as_array().unwrap().len(), 26);
    assert_eq!(v["layout"][9]["name"], "right_finger1_joint1");
    assert_eq!(v["layout"][9]["lower"], 0.0475);
    assert_eq!(v["layout"][9]["upper"], 1.6033);
    assert_eq!(v["content_hash"].as_str().unwrap().len(), 64);
}

#[test]
fn inspect_text_shows_layout_mimics_and_geometry() {
    let o = kite(&["inspect", "embodiments/robotiq_2f85.yaml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("robotiq_2f85  (Urdf body, Floating base, 10 DOF)"), "{s}");
    assert!(s.contains("q[ 9]  finger_joint"), "{s}");
    assert!(s.contains("mimic of finger_joint: -1 * q + 0"), "{s}");
    assert!(s.contains("geometry: "), "{s}");
}

#[test]
fn fk_matches_the_library() {
    let o = kite(&[
        "fk",
        "embodiments/wuji.yaml",
        "--joint",
        "right_finger2_joint1=0.7",
        "--joint",
        "right_finger1_joint3=-0.2",
        "--base",
        "0.1,-0.2,0.3,0.4,-0.5,0.6",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let body = Embodiment::load(root().join("embodiments/wuji.yaml")).unwrap();
    let m = &body.model;
    let mut q = m.neutral_configuration();
    q[..3].copy_from_slice(&[0.1, -0.2, 0.3]);
    q[3..9].copy_from_slice(&rotation_to_6d(nalgebra::Rotation3::from_euler_angles(0.4, -0.5, 0.6).matrix()));
    q[m.layout.slot_index("right_finger2_joint1").unwrap()] = 0.7;
    q[m.layout.slot_index("right_finger1_joint3").unwrap()] = -0.2;
    let cli_q: Vec<f64> = v["q"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(cli_q.len(), 29);
    assert!(cli_q.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-15));
    let poses = m.fk_plan::<f64>().poses(&q);
    let links = v["links"].as_array().unwrap();
    assert_eq!(links.len(), 26);
    for l in links {
        let i = m.link_index(l["link"].as_str().unwrap()).unwrap();
        let p: Vec<f64> = l["position_m"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert!((nalgebra::Vector3::new(p[0], p[1], p[2]) - poses[i].translation.vector).norm() < 1e-12);
    }
}

#[test]
fn fk_full_vector_and_bad_lengths() {
    let q = "0,0,0,1,0,0,0,1,0,0.4";
    let o = kite(&["fk", "embodiments/robotiq_2f85.yaml", "--q", q, "--link", "left_pad"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("left_pad"));
    let o = kite(&["fk", "embodiments/wuji.yaml", "--q", "0,1,2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--q has 3 values; wuji has 29 DOF"), "{}", stderr(&o));
    let o = kite(&["fk", "embodiments/wuji.yaml", "--joint", "right_finger1_joint1=3.0"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("outside the limits"), "{}", stderr(&o));
    let o = kite(&["fk", "embodiments/wuji.yaml", "--joint", "nope=1"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no configuration slot `nope`"), "{}", stderr(&o));
    // A mimic joint is named as such, with the joint it follows.
    let o = kite(&["fk", "embodiments/robotiq_2f85.yaml", "--joint", "left_inner_knuckle_joint=0.3"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("`left_inner_knuckle_joint` is a mimic joint: it follows `finger_joint`"), "{}", stderr(&o));
    let o = kite(&["fk", "embodiments/robotiq_2f85.yaml", "--q", "0,0,0,0,0,0,0,0,0,0.4"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("degenerate"), "{}", stderr(&o));
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let o = kite(&["inspect", "embodiments/no_such_body.yaml"]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(e.starts_with("error: embodiments/no_such_body.yaml"), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let y = dir.path().join("bad.yaml");
    std::fs::write(&y, "name: x\nkind: urdf\nurdf:\n  path: 3\n  extra: 1\n").unwrap();
    let o = kite(&["inspect", y.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("bad.yaml:5:3: urdf: unknown field `extra`"), "{}", stderr(&o));
}

#[test]
fn warnings_reach_stderr() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("r.urdf"),
        "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><gazebo/>\n<joint name=\"j\" type=\"continuous\"><parent link=\"a\"/><child link=\"b\"/></joint></robot>",
    )
    .unwrap();
    std::fs::write(dir.path().join("r.yaml"), "name: r\nkind: urdf\nurdf:\n  path: r.urdf\n").unwrap();
    let o = kite(&["inspect", dir.path().join("r.yaml").to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("skipped <gazebo>: not an element URDF defines"), "{}", stderr(&o));
    assert!(stdout(&o).contains("1 warning(s)"));
}

#[test]
fn closed_stdout_does_not_panic() {
    let mut child = Command::new(kite_bin())
        .args(["inspect", "embodiments/allegro.yaml"])
        .current_dir(root())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end before kite writes (it first loads the body), like `kite ... | head -0`.
    drop(child.stdout.take());
    let mut err = String::new();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    child.wait().unwrap();
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn help_lists_the_commands() {
    let o = kite(&["--help"]);
    assert!(o.status.success());
    let s = stdout(&o);
    for c in ["inspect", "fk", "bench"] {
        assert!(s.contains(c), "{s}");
    }
}

/// `kite hand` refuses durations and rates it cannot honour at parse time
/// (exit 2, the flag and the allowed range named), never with a panic, and
/// honours `--body` in `bench` (a body without the hand's joints is refused).
#[test]
fn hand_durations_rates_and_body_are_validated() {
    for (args, flag, range) in [
        (&["hand", "--fake", "home", "--timeout-s", "nan"][..], "--timeout-s", "(0, 3600]"),
        (&["hand", "--fake", "home", "--timeout-s", "inf"][..], "--timeout-s", "(0, 3600]"),
        (&["hand", "--fake", "home", "--timeout-s=-1"][..], "--timeout-s", "(0, 3600]"),
        (&["hand", "--fake", "bench", "--seconds", "NaN"][..], "--seconds", "(0, 3600]"),
        (&["hand", "--fake", "bench", "--seconds=-1"][..], "--seconds", "(0, 3600]"),
        (&["hand", "--fake", "bench", "--rate-hz", "1e-30"][..], "--rate-hz", "[1, 1000]"),
        (&["hand", "--fake", "bench", "--rate-hz", "1e9"][..], "--rate-hz", "[1, 1000]"),
    ] {
        let o = kite(args);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(flag) && e.contains(range) && !e.contains("panicked"), "{args:?}: {e}");
    }
    let o = kite(&["hand", "--fake", "--body", "embodiments/robotiq_2f85.yaml", "bench", "--seconds", "0.1"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "a body the hand cannot take is bad input: {e}");
    assert!(e.contains("finger_joint") && !e.contains("panicked"), "{e}");
    let o = kite(&["hand", "--fake", "bench", "--seconds", "0.1", "--rate-hz", "200"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("rate 200 Hz"), "{}", stdout(&o));
}

/// Sizes and counts are bounded before anything is allocated or written: a
/// template of 1e14 points, a preview of 100000 examples, a decode of 1e9 pairs
/// are refused with the allowed range, and `synth` writes nothing.
#[test]
fn sizes_and_counts_are_bounded_before_allocation() {
    let o = kite(&["template", "embodiments/robotiq_2f85.yaml", "--points", "100000000000000", "--no-cache"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("100000000000000 template points") && e.contains("65536"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shards");
    let o = kite(&["synth", "embodiments/robotiq_2f85.yaml", "-n", "100", "-o", out.to_str().unwrap(), "--preview", "100000"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("--preview 100000") && e.contains("64"), "{e}");
    assert!(!out.exists(), "a refused synth wrote {}", out.display());
    for cmd in [
        &["plugin", "decode", "x.so", "--body", "embodiments/wuji.yaml", "--examples", "1000000000"][..],
        &["decode", "--latent", "x", "--body", "embodiments/wuji.yaml", "--examples", "0"][..],
    ] {
        let o = kite(cmd);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{cmd:?}: {e}");
        assert!(e.contains("--examples") && e.contains("[1, 100000]"), "{cmd:?}: {e}");
    }
}

/// Inputs that would block or stall the parser are refused at once, the file
/// named: a FIFO given as the body YAML or as its URDF, and a YAML of 200000
/// nested flow sequences.
#[test]
fn fifos_and_deeply_nested_yaml_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("body.yaml");
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo runs");
    assert!(made.success());
    let o = kite(&["inspect", fifo.to_str().unwrap()]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("body.yaml") && e.contains("not a regular file"), "{e}");
    // A body whose URDF is a FIFO.
    let body = dir.path().join("b.yaml");
    let urdf = dir.path().join("r.urdf");
    assert!(Command::new("mkfifo").arg(&urdf).status().unwrap().success());
    std::fs::write(&body, "name: r\nkind: urdf\nurdf:\n  path: r.urdf\n").unwrap();
    let o = kite(&["inspect", body.to_str().unwrap()]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("r.urdf") && e.contains("not a regular file"), "{e}");
    // 200000 nested brackets.
    let nested = dir.path().join("nested.yaml");
    std::fs::write(&nested, format!("name: {}{}\n", "[".repeat(200_000), "]".repeat(200_000))).unwrap();
    let o = kite(&["inspect", nested.to_str().unwrap()]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(e.contains("nested.yaml") && e.contains("line 1") && e.contains("nested more than 64 deep"), "{e}");
}

/// A shard temp file left by a killed `kite synth` (its process gone) is removed
/// by the next run into that directory, which says so.
#[test]
fn synth_removes_the_leftovers_of_a_killed_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("shards");
    std::fs::create_dir_all(&out).unwrap();
    let mut child = Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    let stale = out.join(format!(".shard-00000.safetensors.tmp-{dead}"));
    std::fs::write(&stale, vec![0u8; 4096]).unwrap();
    let o = kite(&["synth", "embodiments/robotiq_2f85.yaml", "-n", "20", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stale.exists(), "the leftover is still there");
    let e = stderr(&o);
    assert!(e.contains(&format!(".shard-00000.safetensors.tmp-{dead}")) && e.contains("interrupted run"), "{e}");
    assert!(out.join("manifest.json").exists());
}

/// Each fault of the simulated hand can be rehearsed from the command line, and
/// the safety layer's reaction is reported: the watchdog after a stalled loop, a
/// disconnect, a device that stops answering, a critical error bit.
#[test]
fn hand_faults_are_injected_on_the_simulated_device() {
    let bench = |fault: &str, seconds: &str| kite(&["hand", "--fake", "bench", "--seconds", seconds, "--fault", fault]);
    let o = bench("late@0.3s", "1");
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("stopped: no command for") && s.contains("the watchdog disabled the joints"), "{s}");
    assert!(s.contains("watchdog: joints disabled") && s.contains("ms after the deadline"), "{s}");
    let o = bench("disconnect@0.3s", "1");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("stopped: device disconnected"), "{}", stdout(&o));
    let o = bench("silent@0.3s", "2");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("stopped: device disconnected (no feedback frame for"), "{}", stdout(&o));
    let o = bench("error-bit@0.3s:4:7", "1");
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("stopped: critical error on") && stdout(&o).contains("transmission slip"), "{}", stdout(&o));
    // Bad specifications and misuse are refused before the hand is touched.
    for (args, expect) in [
        (&["hand", "--fake", "bench", "--fault", "melt@1s"][..], "expected KIND@TIME"),
        (&["hand", "--fake", "bench", "--fault", "late@-1s"][..], "expected KIND@TIME"),
        (&["hand", "--fake", "bench", "--fault", "error-bit@1s:20:7"][..], "expected 0 to 19"),
        (&["hand", "bench", "--fault", "late@1s"][..], "needs --fake"),
        (&["hand", "--fake", "home", "--fault", "late@1s"][..], "bench"),
    ] {
        let o = kite(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(expect), "{args:?}: {}", stderr(&o));
    }
}

/// Two writers never share a dataset directory: a second `kite synth` into a
/// finished dataset is refused unless `--force`, and one into a directory that
/// another process holds is refused naming it, with nothing written.
#[test]
fn synth_outputs_are_locked_and_never_replaced_by_accident() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    let synth = |extra: &[&str]| {
        let mut args = vec!["synth", "embodiments/robotiq_2f85.yaml", "-n", "20", "-o", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        kite(&args)
    };
    let o = synth(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let manifest = std::fs::read(out.join("manifest.json")).unwrap();
    let o = synth(&["--seed", "5"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("holds a dataset already (20 pairs of `robotiq_2f85`)") && stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), manifest, "a refused synth rewrote the manifest");
    // Another process (here: this test) holds the directory.
    let held = kite_core::io::DirLock::acquire(&out).unwrap();
    let o = synth(&["--seed", "5", "--force"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("in use by process") && e.contains(&std::process::id().to_string()), "{e}");
    assert_eq!(std::fs::read(out.join("manifest.json")).unwrap(), manifest, "a refused synth rewrote the manifest");
    let names: Vec<String> = std::fs::read_dir(&out).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names.len(), 2, "a refused synth left files: {names:?}");
    drop(held);
    let o = synth(&["--seed", "5", "--force"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_ne!(std::fs::read(out.join("manifest.json")).unwrap(), manifest, "--force replaced the dataset");
}

/// `kite synth --verify DIR` passes an intact dataset and names the first bad
/// shard (exit 2) after a flipped byte, a deleted shard or an edited count.
#[test]
fn synth_verify_names_the_first_bad_shard() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    let o = kite(&["synth", "embodiments/robotiq_2f85.yaml", "-n", "30", "--shard-size", "10", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let verify = || kite(&["synth", "--verify", out.to_str().unwrap()]);
    let o = verify();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("30 pairs") && stdout(&o).contains("3 shard(s)"), "{}", stdout(&o));
    // A flipped byte in the second shard.
    let shard = out.join("shard-00001.safetensors");
    let good = std::fs::read(&shard).unwrap();
    let mut bad = good.clone();
    let last = bad.len() - 1;
    bad[last] ^= 0x40;
    std::fs::write(&shard, &bad).unwrap();
    let o = verify();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("shard-00001.safetensors") && stderr(&o).contains("SHA-256 mismatch"), "{}", stderr(&o));
    // Deleted.
    std::fs::remove_file(&shard).unwrap();
    let o = verify();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("shard-00001.safetensors") && stderr(&o).contains("shard 1 of the manifest"), "{}", stderr(&o));
    // Restored, then the manifest's count edited.
    std::fs::write(&shard, &good).unwrap();
    assert!(verify().status.success());
    let manifest = out.join("manifest.json");
    let text = std::fs::read_to_string(&manifest).unwrap();
    std::fs::write(&manifest, text.replacen("\"n\": 30", "\"n\": 25", 1)).unwrap();
    let o = verify();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("manifest.json") && stderr(&o).contains("edited"), "{}", stderr(&o));
    // --verify with synthesis arguments is a usage error.
    let o = kite(&["synth", "embodiments/robotiq_2f85.yaml", "--verify", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
}
