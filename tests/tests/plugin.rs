//! `kite onboard` end to end on the tiny recipe, the emitted plugin loaded in
//! a separate process against the in-process decoder, and bad plugin files
//! refused with clear messages (never a crash of the host process).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use kite_core::plugin::bundle::{seal, seal_signed, unseal, SIGNED_TRAILER_LEN};
use kite_core::plugin::loader::Plugin;
use kite_core::plugin::trust::{key_hex, signing_key, TrustPolicy, TrustStore};
use kite_tests::{stderr, stdout};

struct Onboarded {
    dir: tempfile::TempDir,
    plugin: PathBuf,
    checkpoint: PathBuf,
}

fn run(dir: &Path, args: &[&str]) -> Output {
    kite_tests::kite_in(dir, args)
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
    // The verdict on the decoder's bar, in the JSON and in the markdown, agrees with the ratio.
    let meets = report["eval"]["ratio_to_q_init"].as_f64().unwrap() <= 0.5;
    assert_eq!(report["meets_decoder_bar"].as_bool(), Some(meets), "{}", report["meets_decoder_bar"]);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    let verdict = if meets { "**Verdict:** the decoder meets the bar" } else { "**Verdict:** the decoder MISSES the bar" };
    assert!(md.contains(verdict), "{md}");
    assert!(report["plugin_max_abs_diff"].as_f64().unwrap() <= 1e-6, "{}", report["plugin_max_abs_diff"]);
    // The registry of onboarded bodies, beside the latent root, names where everything is (absolute).
    let registry: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.path().join("registry.json")).unwrap()).unwrap();
    let entry = &registry["bodies"]["robotiq_2f85"];
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap().display().to_string();
    assert_eq!(entry["yaml"].as_str(), Some(abs(&kite_tests::root().join("embodiments/robotiq_2f85.yaml")).as_str()), "{entry}");
    assert_eq!(entry["plugin"].as_str(), Some(abs(&plugin).as_str()), "{entry}");
    assert_eq!(entry["checkpoint"].as_str(), Some(abs(Path::new(report["latent"].as_str().unwrap())).as_str()), "{entry}");
    assert_eq!(entry["family"], report["family"]);
    // The checkpoint records each member's YAML, so it finds its family from anywhere
    // (beside checkpoint.json, whose bytes and so the checkpoint's id do not depend on where the project lies).
    let ck = Path::new(report["latent"].as_str().unwrap());
    let kept: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(ck.join("bodies.json")).unwrap()).unwrap();
    assert_eq!(kept.as_array().unwrap().len(), report["family"].as_array().unwrap().len(), "{kept}");
    assert!(kept.as_array().unwrap().iter().all(|m| m["yaml"].as_str().is_some_and(|p| Path::new(p).is_absolute() && Path::new(p).exists())), "{kept}");
    assert!(!std::fs::read_to_string(ck.join("checkpoint.json")).unwrap().contains("\"yaml\""));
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

    // Bad plugin files (re-sealed ones signed with this machine's key, which onboard created and trusted, so
    // that the checks after the signature's are reached).
    let (key, created) = signing_key(&d.join("config"), "unused").unwrap();
    assert!(!created, "onboard created the signing key");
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
    refused(d, &bad("abi99.so", &seal_signed(&other_abi, payload, &key)), None, "plugin ABI version 99");
    // 5. A real shared library without the entry symbol (the C maths library), sealed like a plugin.
    let libm = ["/lib/x86_64-linux-gnu/libm.so.6", "/usr/lib/x86_64-linux-gnu/libm.so.6", "/lib64/libm.so.6"]
        .into_iter()
        .find(|p| Path::new(p).exists())
        .expect("libm");
    refused(d, &bad("libm.so", &seal_signed(&std::fs::read(libm).unwrap(), payload, &key)), None, "missing symbol `kite_plugin_entry`");
    // 6. A plugin for another body than the one being driven.
    refused(d, &ob.plugin, Some("embodiments/barrett.yaml"), "decodes for body `robotiq_2f85`, but the runtime drives `barrett`");
    // 7. A damaged payload under a valid checksum: the plugin itself refuses to open.
    let mut junk = payload.to_vec();
    for b in junk.iter_mut().skip(64).step_by(7) {
        *b = 0xff;
    }
    refused(d, &bad("junk-payload.so", &seal_signed(lib, &junk, &key)), None, "refused to open (bad payload)");
    // 8. A missing file.
    refused(d, &d.join("nowhere.so"), None, "cannot read");
    // The good plugin still loads after all that, and says who signed it.
    let o = run(d, &["plugin", "info", ob.plugin.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains(&format!("signed by key {} (trusted: this machine", key_hex(&key.verifying_key()))), "{}", stdout(&o));

    hostile_plugins(&ob, &key);
}

/// A shared library whose constructor creates the file `marker`: foreign code
/// that announces it ran, in whichever process loads it.
fn foreign_library(dir: &Path, marker: &Path) -> Vec<u8> {
    let src = dir.join("foreign.c");
    let so = dir.join("libforeign.so");
    std::fs::write(
        &src,
        format!(
            "#include <stdio.h>\n__attribute__((constructor)) static void ran(void) {{\n  FILE *f = fopen({:?}, \"w\");\n  if (f) fclose(f);\n}}\n",
            marker.to_str().unwrap()
        ),
    )
    .unwrap();
    let st = Command::new("cc")
        .args(["-shared", "-fPIC", "-o"])
        .arg(&so)
        .arg(&src)
        .status()
        .expect("a C compiler (`cc`, which Rust links with) builds the foreign library");
    assert!(st.success(), "cc failed");
    std::fs::read(so).unwrap()
}

/// Trust: a plugin's code runs inside kite only when a trusted key signed exactly
/// the bytes that are loaded.
fn hostile_plugins(ob: &Onboarded, trusted: &ed25519_dalek::SigningKey) {
    let d = ob.dir.path();
    let marker = d.join("foreign-code-ran");
    let bytes = std::fs::read(&ob.plugin).unwrap();
    let (lib, payload) = unseal(&ob.plugin, &bytes).unwrap();
    let foreign = foreign_library(d, &marker);
    let untrusted = ed25519_dalek::SigningKey::from_bytes(&[42u8; 32]);
    let untrusted_hex = key_hex(&untrusted.verifying_key());
    let write = |name: &str, content: &[u8]| {
        let p = d.join(name);
        std::fs::write(&p, content).unwrap();
        p
    };
    // The positive control: signed by the trusted key, the foreign library's constructor does run
    // (then kite refuses it for its missing entry symbol) - so the marker below can fail.
    refused(d, &write("foreign-trusted.so", &seal_signed(&foreign, payload, trusted)), None, "missing symbol `kite_plugin_entry`");
    assert!(marker.exists(), "the foreign constructor did not run even when trusted: the marker test proves nothing");
    std::fs::remove_file(&marker).unwrap();
    // 1. A foreign library with a valid-looking (recomputed) unsigned trailer.
    refused(d, &write("foreign-unsigned.so", &seal(&foreign, payload)), None, "is not signed");
    // 2. The same, signed by a key outside the trust store: refused, with the command that would trust it.
    let f2 = write("foreign-untrusted.so", &seal_signed(&foreign, payload, &untrusted));
    refused(d, &f2, None, &format!("signed by key {untrusted_hex}, which is not in the trust store"));
    refused(d, &f2, None, &format!("kite plugin trust add {untrusted_hex}"));
    assert!(!marker.exists(), "foreign code ran inside kite");
    // 3. The real plugin, unsigned: refused; with --allow-unsigned it loads, loudly.
    let unsigned = write("unsigned.so", &seal(lib, payload));
    refused(d, &unsigned, None, "--allow-unsigned");
    let o = run(d, &["plugin", "info", unsigned.to_str().unwrap(), "--allow-unsigned"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("WARNING") && stderr(&o).contains("UNSIGNED"), "{}", stderr(&o));
    assert!(stdout(&o).contains("UNSIGNED"), "{}", stdout(&o));
    // 4. Re-sealed after an edit of its metadata (the body's name in the payload's header): the
    //    checksum is recomputed, the signature cannot be.
    let at = bytes.windows(14).position(|w| w == b"\"robotiq_2f85\"").expect("the body's name in the payload");
    assert!(at > lib.len(), "the name is found in the payload");
    let mut edited = bytes.clone();
    edited[at + 12] = b'6';
    let t = edited.len() - SIGNED_TRAILER_LEN;
    let digest = <sha2::Sha256 as sha2::Digest>::digest(&edited[..t]);
    edited[t + 8..t + 40].copy_from_slice(&digest);
    refused(d, &write("edited-meta.so", &edited), None, "signature mismatch");
    // 5. The real plugin signed by the untrusted key: refused until its signer is trusted, again after removal.
    let other = write("other-signer.so", &seal_signed(lib, payload, &untrusted));
    refused(d, &other, None, "not in the trust store");
    let o = run(d, &["plugin", "trust", "add", other.to_str().unwrap(), "--label", "a colleague"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = run(d, &["plugin", "info", other.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("(trusted: a colleague)"), "{}", stdout(&o));
    let o = run(d, &["plugin", "trust", "list"]);
    assert!(stdout(&o).contains(&format!("{untrusted_hex} a colleague")), "{}", stdout(&o));
    assert!(stdout(&o).contains("[this machine's signing key]"), "{}", stdout(&o));
    let o = run(d, &["plugin", "trust", "remove", &untrusted_hex]);
    assert!(o.status.success(), "{}", stderr(&o));
    refused(d, &other, None, "not in the trust store");
    let o = run(d, &["plugin", "trust", "add", "not-a-key"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("64 hex digits"), "{}", stderr(&o));
    // 6. A file swapped between the check and the load (in this process): the loader maps the bytes it
    //    checked, never the path again, so the plugin that loads is the checked one and no foreign code runs.
    let swap = write("swap.so", &bytes);
    let policy = TrustPolicy { store: TrustStore::load(&d.join("config")).unwrap(), allow_unsigned: false };
    let swapped_in = seal_signed(&foreign, payload, trusted);
    let p = Plugin::load_checked_then(&swap, &policy, &|| std::fs::write(&swap, &swapped_in).unwrap()).expect("the checked plugin loads");
    assert_eq!(p.meta().body, "robotiq_2f85");
    assert_eq!(std::fs::read(&swap).unwrap(), swapped_in, "the file was swapped before the load");
    drop(p);
    assert!(!marker.exists(), "the swapped-in foreign code ran in this process");
}
