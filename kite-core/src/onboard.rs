//! `kite onboard`: one command from a body's YAML to a loadable decoder plugin.
//!
//! Stages (each reported with its wall time, each cached or resumable):
//! 1. **template**: the surface template of the new body and of every body of
//!    the family (cached by content hash in `$KITE_CACHE_DIR`);
//! 2. **synthesis**: the new body's held-out evaluation pairs, written as a
//!    dataset (`<out>/heldout/`, reused when its manifest matches the body,
//!    seed and count). Training pairs are synthesized on the fly (recipe
//!    `data: on_the_fly`);
//! 3. **latent**: the shared latent space. If the recipe's family checkpoint
//!    (`<latent root>/<recipe>/checkpoint`) exists and already holds this body
//!    (same content hash), it is reused; if it exists without the body, the
//!    body joins the family and everything retrains jointly, warm-started from
//!    it (paper Sec. 3.4), into `<latent root>/<recipe>+<body>/`; if there is
//!    none, the recipe's family (plus the body) is trained. An interrupted
//!    training resumes from its last checkpoint;
//! 4. **evaluation**: the decoder on the held-out pairs, beside q_init and IK;
//! 5. **plugin**: the plugin file, then loaded back through the ABI and
//!    checked against the in-process decoder on the held-out pairs.
//!
//! The report (`report.json`, `report.md`, `curves.png`) lands in `<out>`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde::Serialize;

use crate::embodiment::Embodiment;
use crate::geometry::{default_cache_dir, Template};
use crate::latent::data::BodyData;
use crate::latent::eval::{evaluate_examples, held_out_seed, BodyEval};
use crate::latent::recipe::Recipe;
use crate::latent::train::{self, Checkpoint, Start};
use crate::plugin::emit::emit;
use crate::plugin::loader::Plugin;
use crate::plugin::runtime::RuntimeDecoder;
use crate::synth::store::{synthesize, Dataset, SynthOptions};

/// Held-out pairs checked through the emitted plugin against the in-process decoder.
pub const PLUGIN_CHECK_EXAMPLES: usize = 50;

pub struct OnboardOptions {
    pub yaml: PathBuf,
    pub recipe: Recipe,
    /// Directory the recipe's family paths are relative to.
    pub recipe_dir: PathBuf,
    /// Report and plugin directory.
    pub out: PathBuf,
    /// Where latent checkpoints live (`<root>/<recipe name>[+<body>]`).
    pub latent_root: PathBuf,
    /// The generic decoder library the plugin is built from.
    pub library: PathBuf,
    /// The registry of onboarded bodies to record this body in (`registry::beside(latent_root)` from the CLI).
    pub registry: Option<PathBuf>,
}

/// Progress events for the CLI's bars.
pub enum Event<'a> {
    StageStart { stage: &'a str, total: u64 },
    Progress { done: u64, message: String },
    StageEnd { stage: &'a str, seconds: f64, note: String },
}

#[derive(Debug, Clone, Serialize)]
pub struct StageTime {
    pub stage: String,
    pub seconds: f64,
    pub note: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct OnboardReport {
    pub body: String,
    pub content_hash: String,
    pub recipe: String,
    pub latent: String,
    pub latent_mode: String,
    pub family: Vec<String>,
    pub stages: Vec<StageTime>,
    pub total_s: f64,
    pub eval: BodyEval,
    pub plugin: PathBuf,
    pub plugin_bytes: u64,
    /// Largest |q_plugin - q_in_process| over the checked pairs.
    pub plugin_max_abs_diff: f64,
    pub plugin_checked_examples: usize,
    /// The ed25519 public key (hex) that signed the plugin: this machine's ([`crate::plugin::trust`]).
    pub plugin_signing_key: String,
    /// Whether the decoder meets [`crate::latent::eval::DECODER_RATIO_BAR`] on the held-out pairs.
    pub meets_decoder_bar: bool,
}

impl OnboardReport {
    /// One sentence: whether the body's decoder meets the bar, and what to do if not.
    pub fn verdict(&self) -> String {
        let bar = crate::latent::eval::DECODER_RATIO_BAR;
        let ratio = self.eval.ratio_to_q_init;
        if self.meets_decoder_bar {
            format!("the decoder meets the bar: its held-out contact error is {ratio:.2} of q_init's (at most {bar:.2})")
        } else {
            format!(
                "the decoder MISSES the bar: its held-out contact error is {ratio:.2} of q_init's (the bar: at most {bar:.2}). \
                 Train longer or larger: a recipe with more `train.steps` (e.g. recipes/precise.yaml), passed with --recipe; \
                 `kite eval-decoder` on the checkpoint shows where the error is"
            )
        }
    }
}

fn same_body(a: &Embodiment, b: &Embodiment) -> bool {
    a.model.name == b.model.name && a.content_hash == b.content_hash
}

/// This machine's host name (the label of its signing key), or "unknown host".
fn host_name() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: gethostname writes at most buf.len() bytes into buf.
    let r = unsafe { libc::gethostname(buf.as_mut_ptr() as *mut libc::c_char, buf.len()) };
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    if r == 0 && end > 0 {
        String::from_utf8_lossy(&buf[..end]).into_owned()
    } else {
        "unknown host".into()
    }
}

pub fn onboard(opts: &OnboardOptions, progress: &(dyn Fn(Event) + Sync)) -> Result<OnboardReport> {
    let t_all = Instant::now();
    let mut stages = Vec::new();
    let r = &opts.recipe;
    let stage = |name: &str, t: Instant, note: String, stages: &mut Vec<StageTime>| {
        let s = t.elapsed().as_secs_f64();
        progress(Event::StageEnd { stage: name, seconds: s, note: note.clone() });
        stages.push(StageTime { stage: name.to_string(), seconds: s, note });
    };

    let body = Embodiment::load(&opts.yaml)?;
    // Held to the end: a second onboarding into this directory is refused, not interleaved.
    let _lock = crate::io::DirLock::acquire(&opts.out)?;

    // 1. Templates.
    let t = Instant::now();
    let family_paths: Vec<PathBuf> = r.family.iter().map(|f| opts.recipe_dir.join(f)).collect();
    progress(Event::StageStart { stage: "template", total: family_paths.len() as u64 + 1 });
    let mut family: Vec<(PathBuf, Embodiment)> = Vec::new();
    for p in &family_paths {
        let b = Embodiment::load(p).with_context(|| format!("recipe `{}` family member {}", r.name, p.display()))?;
        family.push((p.clone(), b));
    }
    let mut cached = 0;
    let (template, hit) = Template::load_or_build(&body, &default_cache_dir())?;
    cached += hit as usize;
    let mut templates = Vec::new();
    for (i, (_, b)) in family.iter().enumerate() {
        let (tpl, hit) = Template::load_or_build(b, &default_cache_dir())?;
        cached += hit as usize;
        templates.push(tpl);
        progress(Event::Progress { done: i as u64 + 2, message: b.model.name.clone() });
    }
    stage("template", t, format!("{} bodies, {cached} from the cache", family.len() + 1), &mut stages);

    // 2. Held-out synthesis for the new body.
    let t = Instant::now();
    let n_eval = r.eval.examples_per_body.max(1) as u64;
    let probe_data = BodyData::new(&body, &template, &r.model, r.seed);
    let eval_seed = held_out_seed(&probe_data);
    drop(probe_data);
    let heldout = opts.out.join("heldout");
    progress(Event::StageStart { stage: "synthesis", total: n_eval });
    let reuse = Dataset::open(&heldout)
        .map(|d| d.manifest.body_hash == body.content_hash && d.manifest.seed == eval_seed && d.manifest.n == n_eval && d.verify().is_ok())
        .unwrap_or(false);
    if !reuse {
        if heldout.exists() {
            std::fs::remove_dir_all(&heldout).with_context(|| format!("{}: cannot replace the old held-out set", heldout.display()))?;
        }
        synthesize(
            &body,
            &template,
            &SynthOptions { n: n_eval, seed: eval_seed, shard_size: n_eval as usize, out_dir: heldout.clone(), force: false },
            &|d| progress(Event::Progress { done: d, message: String::new() }),
        )?;
    }
    let ds = Dataset::open(&heldout)?;
    let mut examples = Vec::new();
    for i in 0..ds.manifest.shards.len() {
        examples.extend(ds.shard(i)?.examples());
    }
    stage("synthesis", t, format!("{n_eval} held-out pairs{}", if reuse { ", reused" } else { "" }), &mut stages);

    // 3. The latent space.
    let t = Instant::now();
    let base_dir = opts.latent_root.join(&r.name);
    let base_ck = Checkpoint::dir(&base_dir);
    let in_family = family.iter().any(|(_, b)| same_body(b, &body));
    if !in_family && family.iter().any(|(_, b)| b.model.name == body.model.name) {
        bail!("{}: the recipe's family has another version of `{}`; edit the recipe's family or rename the body", opts.yaml.display(), body.model.name);
    }
    // A checkpoint that exists but does not read is an error, never overwritten.
    let read = |ck: &Path| -> Result<Option<crate::latent::train::CheckpointInfo>> {
        if !ck.join("checkpoint.json").exists() {
            return Ok(None);
        }
        Ok(Some(Checkpoint::read_info(ck).with_context(|| format!("{}: unreadable; move it away or pass another --latent-root", ck.display()))?))
    };
    let compatible = |i: &crate::latent::train::CheckpointInfo, ck: &Path| -> Result<()> {
        if i.model != r.model || i.recipe.seed != r.seed {
            bail!("{}: trained with another architecture or seed than recipe `{}`; move it away or pass another --latent-root", ck.display(), r.name);
        }
        Ok(())
    };
    let base_info = read(&base_ck)?;
    if let Some(i) = &base_info {
        compatible(i, &base_ck)?;
    }
    let base_has_body = base_info.as_ref().is_some_and(|i| i.family.iter().any(|m| m.name == body.model.name && m.content_hash == body.content_hash));
    let base_complete = base_info.as_ref().is_some_and(|i| i.step >= r.train.steps);
    // The family's members in a checkpoint's order (its heads are stored by position), new ones last.
    let mut pool: Vec<Option<(PathBuf, Embodiment, Template)>> = family.into_iter().zip(templates).map(|((p, b), t)| Some((p, b, t))).collect();
    pool.push(Some((opts.yaml.clone(), body.clone(), template.clone())));
    type Member = (PathBuf, Embodiment, Template);
    fn take(pool: &mut [Option<Member>], name: &str, hash: &str) -> Option<Member> {
        pool.iter_mut().find(|m| m.as_ref().is_some_and(|(_, b, _)| b.model.name == name && b.content_hash == hash)).and_then(Option::take)
    }
    let in_checkpoint_order = |info: &crate::latent::train::CheckpointInfo, ck: &Path, pool: &mut [Option<Member>]| -> Result<Vec<Member>> {
        info.family
            .iter()
            .map(|m| {
                take(pool, &m.name, &m.content_hash).ok_or_else(|| {
                    anyhow::anyhow!(
                        "{}: the checkpoint's body `{}` (hash {}) is not in recipe `{}`'s family as it is now",
                        ck.display(),
                        m.name,
                        crate::plugin::runtime::short(&m.content_hash),
                        r.name
                    )
                })
            })
            .collect()
    };
    let (dir, start, mode, members): (PathBuf, Option<Start>, String, Vec<Member>);
    if let (Some(info), true, true) = (&base_info, base_has_body, base_complete) {
        dir = base_dir.clone();
        start = None;
        mode = "reused".into();
        members = in_checkpoint_order(info, &base_ck, &mut pool)?;
    } else if let (Some(info), true, false) = (&base_info, base_complete, base_has_body) {
        // Extension: the checkpoint's bodies first and in order, then the new one.
        dir = opts.latent_root.join(format!("{}+{}", r.name, body.model.name));
        let mut m = in_checkpoint_order(info, &base_ck, &mut pool)?;
        m.push(take(&mut pool, &body.model.name, &body.content_hash).expect("the new body is in the pool"));
        let ext_ck = Checkpoint::dir(&dir);
        start = match read(&ext_ck)? {
            Some(i) => {
                compatible(&i, &ext_ck)?;
                (i.step < r.train.steps).then_some(Start::Resume)
            }
            None => Some(Start::Extend { from: base_ck.clone(), replace: false }),
        };
        mode = "extended".into();
        members = m;
    } else {
        // Train the recipe's family (with the body if it is not a member), or resume that training.
        dir = if in_family { base_dir.clone() } else { opts.latent_root.join(format!("{}+{}", r.name, body.model.name)) };
        let ck = Checkpoint::dir(&dir);
        let existing = if in_family { base_info.clone() } else { read(&ck)? };
        start = match &existing {
            Some(i) => {
                compatible(i, &ck)?;
                (i.step < r.train.steps).then_some(Start::Resume)
            }
            None => Some(Start::Fresh),
        };
        mode = if in_family { "trained the recipe's family".into() } else { "trained the recipe's family with the body".into() };
        members = match &existing {
            Some(i) => in_checkpoint_order(i, &ck, &mut pool)?,
            None => {
                if in_family {
                    // The body is already a member: drop its extra entry (pushed last).
                    pool.pop();
                }
                pool.iter_mut().filter_map(Option::take).collect()
            }
        };
    }
    let mode = if start.is_none() { "reused".to_string() } else { mode };
    let ck = Checkpoint::dir(&dir);
    let done_steps = Checkpoint::read_info(&ck).map(|i| i.step).unwrap_or(0);
    let data: Vec<BodyData> = members.iter().map(|(_, b, t)| BodyData::new(b, t, &r.model, r.seed)).collect();
    let note;
    if let Some(start) = start {
        progress(Event::StageStart { stage: "latent", total: r.train.steps });
        let (_, summary) = train::train(&data, r, &dir, start, &|p| {
            if p.step % 5 == 0 || p.step == p.steps {
                let mean = p.loss.iter().sum::<f64>() / p.loss.len().max(1) as f64;
                progress(Event::Progress { done: p.step, message: format!("loss {mean:.3}") });
            }
        })?;
        crate::latent::curves::write_curves(&dir, &data)?;
        note = format!(
            "{mode}: {} bodies, {} steps{}",
            data.len(),
            summary.steps,
            summary.resumed_from.map(|s| format!(" (resumed at step {s})")).unwrap_or_default()
        );
    } else {
        progress(Event::StageStart { stage: "latent", total: 1 });
        note = format!("reused {} (step {done_steps})", ck.display());
    }
    stage("latent", t, note, &mut stages);

    // 4. Evaluation on the held-out set.
    let t = Instant::now();
    progress(Event::StageStart { stage: "evaluation", total: 1 });
    let index = data.iter().position(|d| same_body(d.body, &body)).expect("the body is in the trained family");
    let info = Checkpoint::read_info(&ck)?;
    let dev = train::device(crate::latent::recipe::DeviceKind::Flex)?;
    let shapes: Vec<_> = data.iter().map(|d| d.head_shape()).collect();
    let model = Checkpoint::load_model(&ck, info.model.init(&shapes, &dev), false)?;
    let eval = evaluate_examples(&model, index, &data[index], examples.clone(), 200.min(examples.len()), crate::latent::eval::DEFAULT_DECODER_ITERATIONS, &dev);
    stage(
        "evaluation",
        t,
        format!(
            "contact error {:.2} mm (q_init {:.2} mm), ratio {:.2}; iterated x{} {:.2} mm, ratio {:.2}",
            eval.decoder.contact_error_mm,
            eval.q_init.contact_error_mm,
            eval.ratio_to_q_init,
            eval.iterations,
            eval.iterated.contact_error_mm,
            eval.iterated_ratio_to_q_init
        ),
        &mut stages,
    );
    let family_names: Vec<String> = data.iter().map(|d| d.body.model.name.clone()).collect();
    drop(model);
    drop(data);

    // 5. The plugin, then loaded back and checked.
    let t = Instant::now();
    progress(Event::StageStart { stage: "plugin", total: 1 });
    let decoder = RuntimeDecoder::from_checkpoint(&ck, &opts.yaml)?;
    let plugin_path = opts.out.join(format!("kite_decoder_{}.so", body.model.name));
    // Signed with this machine's key (created and trusted on first use).
    let config = crate::plugin::trust::config_dir()?;
    let (key, key_created) = crate::plugin::trust::signing_key(&config, &format!("this machine ({})", host_name()))?;
    let signing_key = crate::plugin::trust::key_hex(&key.verifying_key());
    let bytes = emit(&decoder, &opts.library, &plugin_path, &key)?;
    let plugin = Plugin::load(&plugin_path, &crate::plugin::trust::TrustPolicy::from_config()?)?;
    plugin.expect_body(&body)?;
    let mut max_diff: f64 = 0.0;
    let n_check = PLUGIN_CHECK_EXAMPLES.min(examples.len());
    for e in &examples[..n_check] {
        let z = decoder.encode(&e.contacts[..e.k])?;
        let zp = plugin.encode(&e.contacts[..e.k])?;
        let a = decoder.decode(&z, &e.q_init)?;
        let b = plugin.decode(&zp, &e.q_init)?;
        for (x, y) in a.iter().zip(&b) {
            max_diff = max_diff.max((x - y).abs());
        }
    }
    drop(plugin);
    let created = if key_created { format!(", created now in {} and trusted here", config.display()) } else { String::new() };
    stage(
        "plugin",
        t,
        format!(
            "{} ({:.1} MB), signed by key {}{created}, checked on {n_check} pairs: max |dq| {max_diff:.1e}",
            plugin_path.display(),
            bytes as f64 / 1e6,
            &signing_key[..16]
        ),
        &mut stages,
    );

    let meets_decoder_bar = eval.meets_bar();
    let report = OnboardReport {
        body: body.model.name.clone(),
        content_hash: body.content_hash.clone(),
        recipe: r.name.clone(),
        latent: ck.display().to_string(),
        latent_mode: mode,
        family: family_names,
        stages,
        total_s: t_all.elapsed().as_secs_f64(),
        eval,
        plugin: plugin_path,
        plugin_bytes: bytes,
        plugin_max_abs_diff: max_diff,
        plugin_checked_examples: n_check,
        plugin_signing_key: signing_key,
        meets_decoder_bar,
    };
    write_report(&opts.out, &report, &dir)?;
    if let Some(path) = &opts.registry {
        let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        let entry = crate::registry::Entry {
            yaml: abs(&opts.yaml),
            content_hash: report.content_hash.clone(),
            checkpoint: abs(&ck),
            family: report.family.clone(),
            plugin: abs(&report.plugin),
            report: abs(&opts.out.join("report.json")),
        };
        crate::registry::record(path, &report.body, entry)?;
    }
    Ok(report)
}

fn write_report(out: &Path, r: &OnboardReport, latent_dir: &Path) -> Result<()> {
    crate::io::write_atomic(&out.join("report.json"), serde_json::to_string_pretty(r)?.as_bytes())?;
    let mut md = format!(
        "# KITE onboard: {}\n\nRecipe `{}`; latent space: {} ({}); family: {}.\n\n## Stages\n\n| stage | seconds | share | note |\n|---|---|---|---|\n",
        r.body,
        r.recipe,
        r.latent,
        r.latent_mode,
        r.family.join(", ")
    );
    for s in &r.stages {
        md.push_str(&format!("| {} | {:.1} | {:.0}% | {} |\n", s.stage, s.seconds, 100.0 * s.seconds / r.total_s.max(1e-9), s.note));
    }
    md.push_str(&format!("| total | {:.1} | 100% | |\n\n", r.total_s));
    let e = &r.eval;
    md.push_str(&format!(
        "## Decoder on {} held-out pairs\n\n| | decoder | q_init | IK (true correspondence) |\n|---|---|---|---|\n| contact to body surface (mm) | {:.2} | {:.2} | {:.2} |\n| contact to the picked template point (mm) | {:.2} | {:.2} | {:.2} |\n| contact to the nearest facing body point (mm; normal within {} degrees) | {:.2} | {:.2} | {:.2} |\n| normal error (deg) | {:.2} | {:.2} | {:.2} |\n| time per pair (us) | {:.0} | | {:.0} |\n\nRatio decoder / q_init: {:.2} (surface), {:.2} (picked point). The decoder applied {} times (q <- g(z, q), what the runtime commands): {:.2} mm to the surface, ratio {:.2}, {:.0} us per pair.\n\n",
        e.examples,
        e.decoder.contact_error_mm,
        e.q_init.contact_error_mm,
        e.ik.contact_error_mm,
        e.decoder.selected_point_error_mm,
        e.q_init.selected_point_error_mm,
        e.ik.selected_point_error_mm,
        crate::geometry::FACING_NORMAL_DEG,
        e.decoder.facing_error_mm,
        e.q_init.facing_error_mm,
        e.ik.facing_error_mm,
        e.decoder.normal_error_deg,
        e.q_init.normal_error_deg,
        e.ik.normal_error_deg,
        e.decoder.us_per_sample,
        e.ik.us_per_sample,
        e.ratio_to_q_init,
        e.selected_point_ratio,
        e.iterations,
        e.iterated.contact_error_mm,
        e.iterated_ratio_to_q_init,
        e.iterated.us_per_sample
    ));
    md.push_str(&format!("**Verdict:** {}.\n\n", r.verdict()));
    md.push_str(&format!(
        "## Plugin\n\n`{}` ({:.1} MB). Loaded back through the ABI: max |q_plugin - q_in-process| = {:.1e} over {} pairs.\n\n![training curves](curves.png)\n",
        r.plugin.display(),
        r.plugin_bytes as f64 / 1e6,
        r.plugin_max_abs_diff,
        r.plugin_checked_examples
    ));
    crate::io::write_atomic(&out.join("report.md"), md.as_bytes())?;
    let curves = latent_dir.join("curves.png");
    if curves.exists() {
        let bytes = std::fs::read(&curves).with_context(|| format!("reading {}", curves.display()))?;
        crate::io::write_atomic(&out.join("curves.png"), &bytes)?;
    }
    Ok(())
}
