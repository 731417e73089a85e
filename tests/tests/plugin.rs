//! `kite onboard` end to end on the tiny recipe, the emitted plugin loaded in
//! a separate process against the in-process decoder, and bad plugin files
//! refused with clear messages (never a crash of the host process).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use kite_core::plugin::bundle::{seal, unseal};
use kite_tests::{kite_bin, root, stderr, stdout};

struct Onboarded {
    dir: tempfile::TempDir,
    plugin: PathBuf,
    checkpoint: PathBuf,
}

fn run(dir: &Path, args: &[&str]) -> Output {
    Command::new(kite_bin()).args(args).env("KITE_CACHE_DIR", dir.join("cache")).current_dir(root()).output().unwrap()
}

fn onboard_robotiq() -> Onboarded {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("onboard");
    let latent = dir.path().join("latent");
    let o = run(
        dir.path(),
        &["onboard", "embodiments/robotiq_2f85.yaml", "--recipe", "recipes/tiny.yaml", "-o", out.to_str().unwrap(), "--latent-root", latent.to_str().unwrap()],
    );
    assert!(o.status.success(), "onboard failed: {}\n{}", stdout(&o), stderr(&o));
    let s = stdout(&o);
    for stage in ["template", "synthesis", "latent", "evaluation", "plugin"] {
        assert!(s.contains(stage), "stage `{stage}` not reported:\n{s}");
    }
    let plugin = out.join("kite_decoder_robotiq_2f85.so");
    assert!(plugin.exists());
    for f in ["report.json", "report.md", "curves.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["body"], "robotiq_2f85");
    assert!(report["plugin_max_abs_diff"].as_f64().unwrap() <= 1e-6, "{}", report["plugin_max_abs_diff"]);
    // Onboarding again reuses every stage.
    let o = run(
        dir.path(),
        &["onboard", "embodiments/robotiq_2f85.yaml", "--recipe", "recipes/tiny.yaml", "-o", out.to_str().unwrap(), "--latent-root", latent.to_str().unwrap()],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("reused"), "{}", stdout(&o));
    Onboarded { plugin, checkpoint: latent.join("tiny").join("checkpoint"), dir }
}

fn pairs(o: &Output) -> Vec<serde_json::Value> {
    assert!(o.status.success(), "{}", stderr(o));
    serde_json::from_str::<serde_json::Value>(&stdout(o)).unwrap().as_array().unwrap().clone()
}

fn refused(dir: &Path, file: &Path, body: Option<&str>, expect: &str) {
    let mut args = vec!["plugin", "info", file.to_str().unwrap()];
    if let Some(b) = body {
        args.extend(["--body", b]);
    }
    let o = run(dir, &args);
    // Exit code 2 is kite's error exit; a crash would end the process by a signal (no code).
    assert_eq!(o.status.code(), Some(2), "expected a refusal for {}: {}\n{}", file.display(), stdout(&o), stderr(&o));
    assert!(stderr(&o).contains(expect), "message for {} should mention `{expect}`:\n{}", file.display(), stderr(&o));
}

#[test]
fn onboard_emit_load_and_refuse_bad_plugins() {
    let ob = onboard_robotiq();
    let d = ob.dir.path();

    // Metadata through the ABI.
    let o = run(d, &["plugin", "info", ob.plugin.to_str().unwrap(), "--body", "embodiments/robotiq_2f85.yaml"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("ABI version 1") && s.contains("robotiq_2f85") && s.contains("finger_joint") && s.contains("dim(Z) = 32"), "{s}");

    // The plugin in a separate process decodes exactly like the in-process decoder from the checkpoint.
    let via_plugin =
        pairs(&run(d, &["plugin", "decode", ob.plugin.to_str().unwrap(), "--body", "embodiments/robotiq_2f85.yaml", "--examples", "12", "--seed", "5"]));
    let in_process =
        pairs(&run(d, &["decode", "--latent", ob.checkpoint.to_str().unwrap(), "--body", "embodiments/robotiq_2f85.yaml", "--examples", "12", "--seed", "5"]));
    assert_eq!(via_plugin.len(), 12);
    let mut max_dq: f64 = 0.0;
    let mut moved: f64 = 0.0;
    for (a, b) in via_plugin.iter().zip(&in_process) {
        for key in ["q", "z"] {
            let (x, y) = (a[key].as_array().unwrap(), b[key].as_array().unwrap());
            assert_eq!(x.len(), y.len());
            for (u, v) in x.iter().zip(y) {
                let diff = (u.as_f64().unwrap() - v.as_f64().unwrap()).abs();
                assert!(diff <= 1e-6, "{key}: plugin {u} vs in-process {v}");
                max_dq = max_dq.max(diff);
            }
        }
        for (u, v) in a["q"].as_array().unwrap().iter().zip(a["q_init"].as_array().unwrap()) {
            moved = moved.max((u.as_f64().unwrap() - v.as_f64().unwrap()).abs());
        }
    }
    assert!(moved > 1e-6, "the decoder should move q away from q_init (max move {moved})");
    println!("plugin vs in-process: max |difference| {max_dq:e} over 12 pairs");

    // Bad plugin files.
    let bytes = std::fs::read(&ob.plugin).unwrap();
    let (lib, payload) = unseal(&ob.plugin, &bytes).unwrap();
    let bad = |name: &str, content: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, content).unwrap();
        p
    };
    // 1. Not a library at all.
    refused(d, &bad("text.so", b"this is not a shared library, just text"), None, "no ELF header");
    // 2. Truncated (a copy cut short).
    refused(d, &bad("truncated.so", &bytes[..bytes.len() / 2]), None, "no KITE payload");
    // 3. One byte changed in the payload: the checksum no longer matches.
    let mut flipped = bytes.clone();
    let i = lib.len() + payload.len() / 2;
    flipped[i] ^= 0x5a;
    refused(d, &bad("flipped.so", &flipped), None, "checksum mismatch");
    // 4. A plugin built for another ABI version (its table's version patched, the file resealed).
    let mut other_abi = lib.to_vec();
    let mut pattern = b"KITEAPI\0".to_vec();
    pattern.extend(1u32.to_le_bytes());
    let hits: Vec<usize> = other_abi.windows(pattern.len()).enumerate().filter(|(_, w)| *w == pattern.as_slice()).map(|(i, _)| i).collect();
    assert_eq!(hits.len(), 1, "the ABI table's header should appear once in the library");
    let at = hits[0];
    other_abi[at + 8..at + 12].copy_from_slice(&99u32.to_le_bytes());
    refused(d, &bad("abi99.so", &seal(&other_abi, payload)), None, "plugin ABI version 99");
    // 5. A real shared library without the entry symbol (the C maths library), sealed like a plugin.
    let libm = ["/lib/x86_64-linux-gnu/libm.so.6", "/usr/lib/x86_64-linux-gnu/libm.so.6", "/lib64/libm.so.6"]
        .into_iter()
        .find(|p| Path::new(p).exists())
        .expect("libm");
    refused(d, &bad("libm.so", &seal(&std::fs::read(libm).unwrap(), payload)), None, "missing symbol `kite_plugin_entry`");
    // 6. A plugin for another body than the one being driven.
    refused(d, &ob.plugin, Some("embodiments/barrett.yaml"), "decodes for body `robotiq_2f85`, but the runtime drives `barrett`");
    // 7. A damaged payload under a valid checksum: the plugin itself refuses to open.
    let mut junk = payload.to_vec();
    for b in junk.iter_mut().skip(64).step_by(7) {
        *b = 0xff;
    }
    refused(d, &bad("junk-payload.so", &seal(lib, &junk)), None, "refused to open (bad payload)");
    // 8. A missing file.
    refused(d, &d.join("nowhere.so"), None, "cannot read");
    // The good plugin still loads after all that.
    let o = run(d, &["plugin", "info", ob.plugin.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
}
