//! `kite train-latent` and `kite eval-decoder` end to end on the tiny recipe.

use std::process::Command;

use kite_tests::{kite_bin, root, stderr, stdout};

#[test]
fn train_then_evaluate_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lat");
    let run = |args: &[&str]| Command::new(kite_bin()).args(args).env("KITE_CACHE_DIR", dir.path().join("cache")).current_dir(root()).output().unwrap();
    let o = run(&["train-latent", "--recipe", "recipes/tiny.yaml", "-o", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    assert!(s.contains("trained 12 steps"), "{s}");
    assert!(s.contains("% of its decoder shared"), "{s}");
    for f in ["curves.png", "eval.json", "metrics.jsonl", "checkpoint/model.safetensors", "checkpoint/optimizer.bin", "checkpoint/checkpoint.json"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let ev: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    assert_eq!(ev.as_array().unwrap().len(), 2);
    assert!(ev[0]["q_init"]["contact_error_mm"].as_f64().unwrap() > 1.0, "q_init is off its contacts");
    assert!(ev[0]["ik"]["contact_error_mm"].as_f64().unwrap() < 0.2, "IK with the true correspondence reaches them");
    // ... with the very points that face them; q_init's facing points are off, as its surface is.
    assert!(ev[0]["ik"]["facing_error_mm"].as_f64().unwrap() < 0.2, "{}", ev[0]["ik"]);
    assert!(ev[0]["q_init"]["facing_error_mm"].as_f64().unwrap() >= ev[0]["q_init"]["contact_error_mm"].as_f64().unwrap() - 0.5, "{}", ev[0]["q_init"]);
    let o = run(&["eval-decoder", out.join("checkpoint").to_str().unwrap(), "--examples", "16", "--ik-examples", "4", "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v[1]["body"], "barrett");
    // Resuming a finished run is a no-op that keeps the checkpoint.
    let o = run(&["train-latent", "--recipe", "recipes/tiny.yaml", "-o", out.to_str().unwrap(), "--resume", "--no-eval"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("resumed at step 12"), "{}", stdout(&o));
    // A fresh run over the finished one is refused (nothing removed); --force replaces it.
    let metrics = std::fs::read(out.join("metrics.jsonl")).unwrap();
    let o = run(&["train-latent", "--recipe", "recipes/tiny.yaml", "-o", out.to_str().unwrap(), "--no-eval"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("holds a training run already (checkpoint at step 12)") && stderr(&o).contains("--force"), "{}", stderr(&o));
    assert_eq!(std::fs::read(out.join("metrics.jsonl")).unwrap(), metrics, "a refused run touched metrics.jsonl");
    assert!(out.join("eval.json").exists());
    // While another process holds the directory, every training into it is refused and names that process.
    let held = kite_core::io::DirLock::acquire(&out).unwrap();
    let o = run(&["train-latent", "--recipe", "recipes/tiny.yaml", "-o", out.to_str().unwrap(), "--force", "--no-eval"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("in use by process") && stderr(&o).contains(&std::process::id().to_string()), "{}", stderr(&o));
    assert_eq!(std::fs::read(out.join("metrics.jsonl")).unwrap(), metrics, "a refused run touched metrics.jsonl");
    drop(held);
    let o = run(&["train-latent", "--recipe", "recipes/tiny.yaml", "-o", out.to_str().unwrap(), "--force", "--no-eval"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!out.join("eval.json").exists(), "--force removes the old run's evaluation");
    assert!(stdout(&o).contains("trained 12 steps"), "{}", stdout(&o));
    // A missing checkpoint is a clear error.
    let o = run(&["eval-decoder", dir.path().join("nowhere").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nowhere") && stderr(&o).contains("checkpoint.json"), "{}", stderr(&o));
}
