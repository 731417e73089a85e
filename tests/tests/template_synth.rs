//! `kite template` and `kite synth` end to end, including a full disk and a
//! read-only file system (private tmpfs mounts in a private mount namespace).

use std::path::Path;
use std::process::Command;

use kite_tests::{kite, kite_bin, root, stderr, stdout};

fn cache_env(dir: &Path) -> Vec<(&'static str, String)> {
    vec![("KITE_CACHE_DIR", dir.join("cache").display().to_string())]
}

fn kite_env(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(kite_bin()).args(args).envs(cache_env(dir)).current_dir(root()).output().unwrap()
}

#[test]
fn template_writes_stats_pictures_and_uses_the_cache() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let o = kite_env(&["template", "embodiments/wuji.yaml", "-o", out.to_str().unwrap(), "--json"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["stats"]["points"], 1024);
    assert_eq!(v["cached"], false);
    assert_eq!(v["tokens"].as_array().unwrap().len(), 32);
    for f in ["template.png", "template.mcap", "template.safetensors"] {
        let p = out.join(f);
        assert!(p.exists() && std::fs::metadata(&p).unwrap().len() > 1000, "{f}");
    }
    let png = std::fs::read(out.join("template.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let o = kite_env(&["template", "embodiments/wuji.yaml", "-o", out.to_str().unwrap(), "--json"], dir.path());
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["cached"], true, "second run reads the cache");
    let o = kite_env(&["template", "embodiments/human.yaml", "-o", out.to_str().unwrap()], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("human: 1024 template points"), "{}", stdout(&o));
}

#[test]
fn synth_writes_a_dataset_and_a_preview() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ds");
    let o = kite_env(
        &["synth", "embodiments/wuji.yaml", "-n", "3000", "--seed", "1", "-o", out.to_str().unwrap(), "--shard-size", "1000", "--preview", "4"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("3000 pairs in 3 shard(s)"), "{}", stdout(&o));
    let m: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["n"], 3000);
    assert_eq!(m["dof"], 29);
    assert_eq!(m["shards"].as_array().unwrap().len(), 3);
    assert!(out.join("preview.png").exists());
    let o = kite(&["synth", "embodiments/wuji.yaml", "-n", "0", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("N = 0"), "{}", stderr(&o));
}

/// Runs `kite synth` with its output on a tmpfs of `size` (or read-only) inside a
/// private mount namespace and lists what is left in the output directory.
fn synth_on_small_fs(mount_opts: &str, args: &str) -> (i32, String, String) {
    let dir = tempfile::tempdir().unwrap();
    let mnt = dir.path().join("mnt");
    std::fs::create_dir_all(&mnt).unwrap();
    let script = format!(
        "set -u; mount -t tmpfs -o {mount_opts} tmpfs '{m}' || exit 90; '{kite}' synth embodiments/robotiq_2f85.yaml {args} -o '{m}/out'; rc=$?; echo LEFT:; ls -A '{m}/out' 2>/dev/null; exit $rc",
        m = mnt.display(),
        kite = kite_bin().display()
    );
    let o =
        Command::new("unshare").args(["-m", "sh", "-c", &script]).envs(cache_env(dir.path())).current_dir(root()).output().expect("unshare (util-linux) runs");
    let code = o.status.code().unwrap_or(-1);
    assert_ne!(code, 90, "could not mount a tmpfs in a private mount namespace: {}", stderr(&o));
    (code, stdout(&o), stderr(&o))
}

#[test]
fn full_disk_leaves_no_partial_shard() {
    // 1 MiB holds three shards of 1000 Robotiq pairs (~300 kB each); the fourth fails with ENOSPC.
    let (code, out, err) = synth_on_small_fs("size=1m", "-n 10000 --shard-size 1000");
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("No space left on device") && err.contains("shard-0000"), "{err}");
    let left: Vec<&str> = out.split("LEFT:").nth(1).unwrap_or("").split_whitespace().collect();
    assert!(left.is_empty(), "files left behind: {left:?}");
}

#[test]
fn read_only_file_system_is_a_clear_error() {
    let (code, out, err) = synth_on_small_fs("ro,size=1m", "-n 100");
    assert_eq!(code, 2, "{out}{err}");
    assert!(err.contains("/out") && err.contains("Read-only file system"), "{err}");
}
