//! Benchmarks behind `kite bench ...`. Each reports its own rate beside a
//! reference implementation measured in the same run, as a ratio.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use rand::SeedableRng;
use serde::Serialize;

use crate::embodiment::{Embodiment, Pose};

/// A decoder under test: (z, q) -> q'.
type DecodeFn<'a> = dyn Fn(&[f32], &[f64]) -> anyhow::Result<Vec<f64>> + 'a;

#[derive(Debug, Clone)]
pub struct FkBenchOptions {
    pub body: PathBuf,
    /// Configurations per timed batch.
    pub n: usize,
    /// Timed repetitions; the best is reported (machines here are noisy).
    pub repeats: usize,
    /// Python interpreter with pinocchio (`pin`) installed, for the reference.
    pub python: Option<PathBuf>,
    /// The URDF pinocchio loads (the body's own URDF by default).
    pub reference_script: PathBuf,
}

#[derive(Debug, Serialize)]
pub struct FkBenchReport {
    pub body: String,
    pub links: usize,
    pub dof: usize,
    pub n: usize,
    pub threads: usize,
    pub f64_one_thread_per_s: f64,
    pub f32_one_thread_per_s: f64,
    pub f64_all_threads_per_s: f64,
    pub f32_all_threads_per_s: f64,
    pub pinocchio: Option<serde_json::Value>,
    /// KITE f64 one thread / pinocchio FK + frame placements (> 1 means KITE is faster).
    pub ratio_vs_pinocchio_one_thread: Option<f64>,
}

fn best_rate(repeats: usize, n: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    let mut best = f64::INFINITY;
    for _ in 0..repeats {
        let t = Instant::now();
        f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    n as f64 / best
}

pub fn fk(opts: &FkBenchOptions) -> anyhow::Result<FkBenchReport> {
    let body = Embodiment::load(&opts.body)?;
    let model = &body.model;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let q64: Vec<f64> = (0..opts.n).flat_map(|_| model.sample_configuration(&mut rng, 0.4)).collect();
    let q32: Vec<f32> = q64.iter().map(|&v| v as f32).collect();
    let p64 = model.fk_plan::<f64>();
    let p32 = model.fk_plan::<f32>();
    let l = p64.n_links();
    let mut o64 = vec![Pose::<f64>::identity(); opts.n * l];
    let mut o32 = vec![Pose::<f32>::identity(); opts.n * l];
    let f64_1 = best_rate(opts.repeats, opts.n, || p64.forward_batch(&q64, &mut o64));
    let f32_1 = best_rate(opts.repeats, opts.n, || p32.forward_batch(&q32, &mut o32));
    let f64_n = best_rate(opts.repeats, opts.n, || p64.forward_batch_par(&q64, &mut o64));
    let f32_n = best_rate(opts.repeats, opts.n, || p32.forward_batch_par(&q32, &mut o32));

    let pinocchio = match &opts.python {
        None => None,
        Some(py) => {
            let urdf = body
                .source_files
                .iter()
                .find(|f| f.extension().is_some_and(|e| e == "urdf"))
                .ok_or_else(|| anyhow::anyhow!("{} has no URDF for pinocchio to load", opts.body.display()))?;
            Some(run_pinocchio(py, &opts.reference_script, urdf, opts.n.min(100_000))?)
        }
    };
    let ratio = pinocchio.as_ref().and_then(|p| p.get("fk_plus_frames_per_s")).and_then(|v| v.as_f64()).map(|r| f64_1 / r);
    Ok(FkBenchReport {
        body: model.name.clone(),
        links: l,
        dof: model.dof(),
        n: opts.n,
        threads: rayon::current_num_threads(),
        f64_one_thread_per_s: f64_1,
        f32_one_thread_per_s: f32_1,
        f64_all_threads_per_s: f64_n,
        f32_all_threads_per_s: f32_n,
        pinocchio,
        ratio_vs_pinocchio_one_thread: ratio,
    })
}

fn run_pinocchio(python: &Path, script: &Path, urdf: &Path, n: usize) -> anyhow::Result<serde_json::Value> {
    let out = Command::new(python)
        .arg(script)
        .arg(urdf)
        .args(["--n", &n.to_string(), "--json"])
        .output()
        .map_err(|e| anyhow::anyhow!("cannot run {} {}: {e}", python.display(), script.display()))?;
    if !out.status.success() {
        anyhow::bail!("the pinocchio reference failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim());
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or("");
    serde_json::from_str(line).map_err(|e| anyhow::anyhow!("the pinocchio reference printed no JSON result ({e}): {text}"))
}

/// KITE's in-memory runs per NumPy run in `kite bench synth`: each is about
/// 1/15 as long as NumPy's, on two threads, so a short disturbance on either
/// core moves it more; more runs make its median as steady.
pub const KITE_RUNS_PER_REPEAT: usize = 5;

#[derive(Debug, Clone)]
pub struct SynthBenchOptions {
    pub body: PathBuf,
    pub n: u64,
    pub seed: u64,
    /// Timed in-memory runs of the NumPy reference; KITE's are
    /// [`KITE_RUNS_PER_REPEAT`] times as many. Medians are compared.
    pub repeats: usize,
    pub out: Option<PathBuf>,
    pub python: Option<PathBuf>,
    pub reference_script: PathBuf,
}

#[derive(Debug, Serialize)]
pub struct SynthBenchReport {
    pub body: String,
    pub dof: usize,
    pub n: u64,
    pub threads: usize,
    /// Median of the in-memory runs.
    pub kite_generate_s: f64,
    pub kite_generate_runs_s: Vec<f64>,
    pub kite_write_s: f64,
    pub bytes_written: u64,
    /// The reference's median in-memory run (its JSON line).
    pub numpy: Option<serde_json::Value>,
    /// Seconds of each in-memory reference run.
    pub numpy_runs_s: Vec<f64>,
    pub numpy_write: Option<serde_json::Value>,
    /// KITE pairs/s over NumPy pairs/s, both in memory (medians).
    pub ratio_generate: Option<f64>,
    /// Both generating and writing shards to disk.
    pub ratio_write: Option<f64>,
    /// The reference with `--dtype float32` (KITE's arithmetic precision): median run and every run.
    pub numpy_f32: Option<serde_json::Value>,
    pub numpy_f32_runs_s: Vec<f64>,
    /// KITE over the float32 reference, in memory (medians).
    pub ratio_generate_f32: Option<f64>,
}

/// The template and model as JSON for `scripts/synth_reference.py`.
pub fn template_json(body: &Embodiment, template: &crate::geometry::Template) -> anyhow::Result<serde_json::Value> {
    let m = &body.model;
    let urdf = body
        .source_files
        .iter()
        .find(|f| f.extension().is_some_and(|e| e == "urdf"))
        .ok_or_else(|| anyhow::anyhow!("{} has no URDF for the NumPy reference", body.path.display()))?;
    if m.skin.is_some() {
        anyhow::bail!("the NumPy reference handles URDF bodies only");
    }
    Ok(serde_json::json!({
        "body": m.name,
        "urdf": std::fs::canonicalize(urdf)?.display().to_string(),
        "floating": m.layout.base == crate::embodiment::BaseKind::Floating,
        "links": m.links.iter().map(|l| l.name.clone()).collect::<Vec<_>>(),
        "link_parent_joint": m.links.iter().map(|l| l.parent_joint.map(|j| m.joints[j].name.clone())).collect::<Vec<_>>(),
        "slots": m.layout.slots.iter().map(|s| serde_json::json!({
            "name": s.name,
            "lower": s.lower.is_finite().then_some(s.lower),
            "upper": s.upper.is_finite().then_some(s.upper),
            "joint": s.joint.map(|j| m.joints[j].name.clone()),
        })).collect::<Vec<_>>(),
        "point_link": template.points.iter().map(|p| p.link).collect::<Vec<_>>(),
        "local_position": template.points.iter().map(|p| [p.local_position.x, p.local_position.y, p.local_position.z]).collect::<Vec<_>>(),
        "local_normal": template.points.iter().map(|p| [p.local_normal.x, p.local_normal.y, p.local_normal.z]).collect::<Vec<_>>(),
        "slot_affects": m.slot_affects.iter().map(|row| row.iter().map(|&a| a as u8).collect::<Vec<_>>()).collect::<Vec<_>>(),
    }))
}

pub fn synth(opts: &SynthBenchOptions) -> anyhow::Result<SynthBenchReport> {
    use crate::geometry::{default_cache_dir, Template};
    use crate::synth::store::{synthesize, Shard, SynthOptions, DEFAULT_SHARD_SIZE};
    use crate::synth::Sampler;
    if opts.n == 0 {
        anyhow::bail!("--n must be at least 1");
    }
    if opts.repeats == 0 {
        anyhow::bail!("--repeats must be at least 1");
    }
    let body = Embodiment::load(&opts.body)?;
    let (template, _) = Template::load_or_build(&body, &default_cache_dir())?;
    let sampler = Sampler::new(&body.model, &template);
    // In memory: the same shards synthesize() writes, into one reused shard as there.
    let mut shard = Shard::empty(sampler.dof());
    let mut generate_runs = Vec::with_capacity(KITE_RUNS_PER_REPEAT * opts.repeats);
    for _ in 0..KITE_RUNS_PER_REPEAT * opts.repeats {
        let t = Instant::now();
        let mut start = 0u64;
        while start < opts.n {
            let count = (opts.n - start).min(DEFAULT_SHARD_SIZE as u64) as usize;
            shard.generate_into(&sampler, opts.seed, start, count);
            std::hint::black_box(&shard);
            start += count as u64;
        }
        generate_runs.push(t.elapsed().as_secs_f64());
    }
    let generate_s = median(&generate_runs);
    let tmp = std::env::temp_dir().join(format!("kite-bench-synth-{}", std::process::id()));
    let out = opts.out.clone().unwrap_or_else(|| tmp.clone());
    let t = Instant::now();
    let manifest =
        synthesize(&body, &template, &SynthOptions { n: opts.n, seed: opts.seed, shard_size: DEFAULT_SHARD_SIZE, out_dir: out.clone(), force: true }, &|_| {})?;
    let write_s = t.elapsed().as_secs_f64();
    let bytes: u64 = manifest.shards.iter().filter_map(|s| std::fs::metadata(out.join(&s.file)).ok()).map(|m| m.len()).sum();
    if opts.out.is_none() {
        let _ = std::fs::remove_dir_all(&tmp);
    }
    let (mut numpy, mut numpy_write, mut numpy_runs) = (None, None, Vec::new());
    let (mut numpy_f32, mut numpy_f32_runs) = (None, Vec::new());
    if let Some(py) = &opts.python {
        let json_path = std::env::temp_dir().join(format!("kite-bench-template-{}.json", std::process::id()));
        std::fs::write(&json_path, serde_json::to_string(&template_json(&body, &template)?)?)?;
        let run = |extra: &[&str]| -> anyhow::Result<serde_json::Value> {
            let o = Command::new(py)
                .arg(&opts.reference_script)
                .arg("--template")
                .arg(&json_path)
                .args(["--n", &opts.n.to_string(), "--seed", &opts.seed.to_string(), "--json"])
                .args(extra)
                .output()
                .map_err(|e| anyhow::anyhow!("cannot run {}: {e}", py.display()))?;
            if !o.status.success() {
                anyhow::bail!("the NumPy reference failed ({}): {}", o.status, String::from_utf8_lossy(&o.stderr).trim());
            }
            let text = String::from_utf8_lossy(&o.stdout);
            let line = text.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or("");
            Ok(serde_json::from_str(line)?)
        };
        let secs = |v: &serde_json::Value| v.get("seconds").and_then(|x| x.as_f64()).unwrap_or(f64::NAN);
        // The median of `repeats` in-memory runs, and every run's seconds.
        let median_run = |extra: &[&str]| -> anyhow::Result<(serde_json::Value, Vec<f64>)> {
            let runs: Vec<serde_json::Value> = (0..opts.repeats).map(|_| run(extra)).collect::<anyhow::Result<_>>()?;
            let all: Vec<f64> = runs.iter().map(secs).collect();
            let mid = median(&all);
            let pick = runs.into_iter().find(|r| secs(r).total_cmp(&mid).is_eq()).expect("the median is one of the runs");
            Ok((pick, all))
        };
        let (m, all) = median_run(&[])?;
        (numpy, numpy_runs) = (Some(m), all);
        // KITE computes in f32, so the reference in float32 arithmetic too.
        let (m, all) = median_run(&["--dtype", "float32"])?;
        (numpy_f32, numpy_f32_runs) = (Some(m), all);
        let wdir = std::env::temp_dir().join(format!("kite-bench-numpy-{}", std::process::id()));
        std::fs::create_dir_all(&wdir)?;
        numpy_write = Some(run(&["--write", wdir.to_str().unwrap_or(".")])?);
        let _ = std::fs::remove_dir_all(&wdir);
        let _ = std::fs::remove_file(&json_path);
    }
    let rate = |v: &Option<serde_json::Value>| v.as_ref().and_then(|p| p.get("pairs_per_s")).and_then(|x| x.as_f64());
    let kite_rate = opts.n as f64 / generate_s;
    let kite_wrate = opts.n as f64 / write_s;
    Ok(SynthBenchReport {
        body: body.model.name.clone(),
        dof: body.model.dof(),
        n: opts.n,
        threads: rayon::current_num_threads(),
        kite_generate_s: generate_s,
        kite_generate_runs_s: generate_runs,
        kite_write_s: write_s,
        bytes_written: bytes,
        ratio_generate: rate(&numpy).map(|r| kite_rate / r),
        ratio_generate_f32: rate(&numpy_f32).map(|r| kite_rate / r),
        numpy_f32,
        numpy_f32_runs_s: numpy_f32_runs,
        ratio_write: rate(&numpy_write).map(|r| kite_wrate / r),
        numpy,
        numpy_runs_s: numpy_runs,
        numpy_write,
    })
}

#[derive(Debug, Serialize)]
pub struct LatentBenchReport {
    pub recipe: String,
    pub bodies: Vec<String>,
    pub batch_per_body: usize,
    pub train_steps_per_s: f64,
    pub train_pairs_per_s: f64,
    /// Decoding one (z, q) for Wuji (else the last body of the family) on one
    /// thread as the runtime does (the single-example decoder), microseconds.
    pub decode_one_us: f64,
    /// The same with burn's forward for a batch of one (the reference), microseconds.
    pub decode_burn_us: f64,
    /// Largest |single-example decoder - burn's forward| over the timed examples (residual coordinates).
    pub kernel_max_abs_diff: f32,
    /// Of `decode_one_us`, the decoder's inputs (FK, body tokens, their Jacobian), microseconds.
    pub decode_inputs_us: f64,
    pub decode_one_body: String,
    /// Training on fixed batches beside PyTorch, when a Python was given.
    pub torch: Option<TorchTraining>,
}

/// One fixed training batch per body (the recipe's batch size), the same
/// weights: training steps (forward, backward, Adam) per second in KITE and in
/// PyTorch on all cores, and the loss of Eq. 5 each computes before any step
/// (the two should agree: the same network).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TorchTraining {
    pub version: String,
    pub kite_steps_per_s: f64,
    pub torch_steps_per_s: f64,
    pub kite_initial_loss: f64,
    pub torch_initial_loss: f64,
}

/// Training steps per second with a recipe's model and batch (on-the-fly data included), and the
/// latency of decoding one (z, q_init) on one thread (token FK included), the runtime's
/// single-example decoder beside burn's forward. With `torch` (a Python with PyTorch and
/// `scripts/torch_latent_reference.py`), also training on fixed batches beside PyTorch.
pub fn latent(recipe: &crate::latent::recipe::Recipe, family: &[PathBuf], steps: u64, torch: Option<(&Path, &Path)>) -> anyhow::Result<LatentBenchReport> {
    use crate::geometry::{default_cache_dir, Template};
    use crate::latent::data::BodyData;
    use crate::latent::train::{self, Start};
    let bodies: Vec<Embodiment> = family.iter().map(Embodiment::load).collect::<Result<_, _>>()?;
    let templates: Vec<Template> = bodies.iter().map(|b| Template::load_or_build(b, &default_cache_dir()).map(|t| t.0)).collect::<Result<_, _>>()?;
    let data: Vec<BodyData> = bodies.iter().zip(&templates).map(|(b, t)| BodyData::new(b, t, &recipe.model, recipe.seed)).collect();
    let mut r = recipe.clone();
    r.train.steps = steps + 2;
    r.train.checkpoint_every = u64::MAX;
    r.train.warmup_steps = 1;
    let out = std::env::temp_dir().join(format!("kite-bench-latent-{}", std::process::id()));
    let t_start = std::sync::Mutex::new(None::<Instant>);
    let t_end = std::sync::Mutex::new(None::<Instant>);
    let (model, _) = train::train(&data, &r, &out, Start::Fresh, &|p| {
        if p.step == 2 {
            *t_start.lock().unwrap() = Some(Instant::now());
        }
        if p.step == steps + 2 {
            *t_end.lock().unwrap() = Some(Instant::now());
        }
    })?;
    let _ = std::fs::remove_dir_all(&out);
    let secs = t_end.lock().unwrap().unwrap().duration_since(t_start.lock().unwrap().unwrap()).as_secs_f64();
    let last = data.iter().position(|d| d.body.model.name == "wuji").unwrap_or(data.len() - 1);
    let d = &data[last];
    let dev = train::device(r.device)?;
    let torch = match torch {
        Some((python, script)) => Some(torch_training(python, script, &model, &data, &r, steps)?),
        None => None,
    };
    let model = burn::module::Module::valid(&model);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let examples: Vec<_> = (0..200u64).map(|i| d.sampler.example(99, i, &mut crate::synth::Scratch::default())).collect();
    // z for each example, computed beforehand: the runtime receives z from the policy.
    let zs: Vec<burn::tensor::Tensor<2>> = examples
        .iter()
        .map(|e| {
            let b = crate::latent::data::Batch::from_examples(d, vec![e.clone()]);
            let (c, p) = train::contact_tensors(&b, &dev);
            model.encode(c, p)
        })
        .collect();
    // z as the runtime gets it (the refinement, when the recipe has one, reads its anchors).
    let z_values: Vec<Vec<f32>> = zs.iter().map(|z| z.clone().into_data().try_to_vec::<f32>().expect("f32 latents")).collect();
    let (refinement, anchors) = (model.decoder.refinement(), model.decoder.anchor_count());
    // Microseconds per example of `pass` over all examples, best of 3, on one thread.
    let best_us = |pass: &(dyn Fn() + Sync)| -> f64 {
        one.install(|| {
            (0..3)
                .map(|_| {
                    let t = Instant::now();
                    pass();
                    t.elapsed().as_secs_f64() * 1e6 / examples.len() as f64
                })
                .fold(f64::INFINITY, f64::min)
        })
    };
    // The runtime's path: the inputs, the single-example decoder, the coding, the refinement.
    let kernel = crate::latent::kernel::DecoderKernel::new(&model.decoder, &model.heads[last]).map_err(anyhow::Error::msg)?;
    let finish = |e: &crate::synth::Example, zv: &[f32], pred: &[f32]| {
        let q = d.coding.apply(&e.q_init, pred);
        crate::latent::refine::refine_decoded(d, &refinement, anchors, zv, q)
    };
    let us = best_us(&|| {
        for (e, zv) in examples.iter().zip(&z_values) {
            let inputs = d.decoder_inputs(&[&e.q_init]);
            std::hint::black_box(finish(e, zv, &kernel.forward(zv, &inputs)));
        }
    });
    // The reference: the same steps with burn's forward for a batch of one.
    let burn_forward = |e: &crate::synth::Example, z: &burn::tensor::Tensor<2>| -> Vec<f32> {
        let inputs = d.decoder_inputs(&[&e.q_init]);
        model.decode(last, z.clone(), train::decoder_tensors(&inputs, &dev)).into_data().try_to_vec::<f32>().expect("f32 residuals")
    };
    let burn_us = best_us(&|| {
        for ((e, z), zv) in examples.iter().zip(&zs).zip(&z_values) {
            std::hint::black_box(finish(e, zv, &burn_forward(e, z)));
        }
    });
    let kernel_max_abs_diff = examples
        .iter()
        .zip(&zs)
        .zip(&z_values)
        .map(|((e, z), zv)| {
            let a = kernel.forward(zv, &d.decoder_inputs(&[&e.q_init]));
            a.iter().zip(&burn_forward(e, z)).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
        })
        .fold(0.0f32, f32::max);
    // The part of it spent outside the network: FK, the body tokens and their Jacobian.
    let inputs_us = best_us(&|| {
        for e in &examples {
            std::hint::black_box(d.decoder_inputs(&[&e.q_init]));
        }
    });
    Ok(LatentBenchReport {
        recipe: r.name.clone(),
        bodies: data.iter().map(|d| d.body.model.name.clone()).collect(),
        batch_per_body: r.train.batch_per_body,
        train_steps_per_s: steps as f64 / secs,
        train_pairs_per_s: (steps as usize * r.train.batch_per_body * data.len()) as f64 / secs,
        decode_one_us: us,
        decode_burn_us: burn_us,
        kernel_max_abs_diff,
        decode_inputs_us: inputs_us,
        decode_one_body: d.body.model.name.clone(),
        torch,
    })
}

/// Untimed first steps of each side's fixed-batch training (allocator and cache warm-up);
/// `scripts/torch_latent_reference.py` skips as many.
const TORCH_WARMUP_STEPS: u64 = 2;

/// Training on fixed batches, KITE (burn) beside PyTorch: see [`TorchTraining`].
fn torch_training(
    python: &Path,
    script: &Path,
    model: &crate::latent::model::LatentModel,
    data: &[crate::latent::data::BodyData],
    r: &crate::latent::recipe::Recipe,
    steps: u64,
) -> anyhow::Result<TorchTraining> {
    use crate::latent::train;
    use burn::module::Module;
    use burn::optim::{AdamConfig, GradientsParams};
    use burn::store::{ModuleSnapshot, SafetensorsStore};
    if r.model.anchors != crate::latent::model::AnchorMode::SortedContacts {
        anyhow::bail!("the PyTorch reference implements the sorted-contact anchors only; recipe `{}` uses learnt pointers", r.name);
    }
    let dir = tempfile::tempdir()?;
    let mut store = SafetensorsStore::from_file(dir.path().join("model.safetensors")).overwrite(true);
    model.valid().save_into(&mut store).map_err(|e| anyhow::anyhow!("saving the weights for the PyTorch reference: {e}"))?;
    let b = r.train.batch_per_body;
    let batches: Vec<crate::latent::data::Batch> = data.iter().map(|d| d.training_batch(0, b)).collect();
    let mut tensors = Vec::new();
    for (e, bt) in batches.iter().enumerate() {
        let pad: Vec<f32> = bt.pad.iter().map(|&p| f32::from(u8::from(p))).collect();
        let (k, f) = (crate::synth::K_MAX, crate::synth::CONTACT_FEATURES);
        tensors.push((format!("b{e}.contacts"), le_bytes(&bt.contacts), vec![bt.n, k, f]));
        tensors.push((format!("b{e}.pad"), le_bytes(&pad), vec![bt.n, k]));
        tensors.extend(decoder_input_tensors(&format!("b{e}."), &[&bt.decoder]));
        tensors.push((format!("b{e}.target"), le_bytes(&bt.target), vec![bt.n, bt.out_dim]));
    }
    write_f32_tensors(&dir.path().join("inputs.safetensors"), &tensors)?;
    let mut cfg = r.model.reference_config(data[0].attention_tokens);
    cfg["bodies"] = data.len().into();
    cfg["lr"] = r.train.lr.into();
    cfg["weight_decay"] = r.train.weight_decay.into();
    std::fs::write(dir.path().join("config.json"), serde_json::to_string(&cfg)?)?;

    // KITE: the same steps (forward, backward, Adam at the recipe's lr) on the same batches.
    let dev = train::device(r.device)?.autodiff();
    let uploads: Vec<_> = batches.iter().map(|bt| train::batch_tensors(bt, &dev)).collect();
    let loss_of = |m: &crate::latent::model::LatentModel| {
        let mut total: Option<burn::tensor::Tensor<1>> = None;
        for (e, (c, p, inputs, g)) in uploads.iter().enumerate() {
            let inputs = crate::latent::model::DecoderTensors {
                tokens: inputs.tokens.clone(),
                normals: inputs.normals.clone(),
                tokens_body: inputs.tokens_body.clone(),
                base_rotation: inputs.base_rotation.clone(),
                q_norm: inputs.q_norm.clone(),
                jacobian: inputs.jacobian.clone(),
                attention_tokens: inputs.attention_tokens,
            };
            let l = (m.decode(e, m.encode(c.clone(), p.clone()), inputs) - g.clone()).powi_scalar(2).mean();
            total = Some(match total {
                None => l,
                Some(x) => x + l,
            });
        }
        total.expect("a family has at least one body")
    };
    let mut m = model.clone();
    let initial_loss = loss_of(&m).into_scalar::<f32>() as f64;
    let mut optimizer = AdamConfig::new().with_weight_decay(Some(burn::optim::decay::WeightDecayConfig::new(r.train.weight_decay as f32))).init();
    let mut t = Instant::now();
    for step in 0..TORCH_WARMUP_STEPS + steps {
        if step == TORCH_WARMUP_STEPS {
            t = Instant::now();
        }
        let l = loss_of(&m);
        let grads = GradientsParams::from_grads(l.backward(), &m);
        m = optimizer.step(r.train.lr, m, grads);
    }
    let kite_steps_per_s = steps as f64 / t.elapsed().as_secs_f64();

    let (v, version) = run_torch_reference(python, script, dir.path(), &["--train", &steps.to_string()])?;
    let num = |k: &str| v.get(k).and_then(|x| x.as_f64()).ok_or_else(|| anyhow::anyhow!("the PyTorch reference's output lacks `{k}`: {v}"));
    Ok(TorchTraining {
        version,
        kite_steps_per_s,
        torch_steps_per_s: num("steps_per_s")?,
        kite_initial_loss: initial_loss,
        torch_initial_loss: num("initial_loss")?,
    })
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct PluginBenchReport {
    pub body: String,
    pub dof: usize,
    pub calls: usize,
    /// Through the signed plugin (what the runtime loads).
    pub plugin_us: f64,
    /// Through the same library and payload sealed without a signature, loaded in the same run
    /// (the decode path does not depend on the signature: the ratio shows it costs nothing).
    pub unsigned_plugin_us: f64,
    /// Reading the signed file and verifying its checksum and signature at load time, ms.
    pub signed_verify_ms: f64,
    /// The same for the unsigned copy (checksum only), ms.
    pub unsigned_verify_ms: f64,
    /// The checks alone on bytes in memory, best of 5: checksum and signature of the signed file, ms.
    pub signed_check_ms: f64,
    /// The same for the unsigned copy (checksum only), ms.
    pub unsigned_check_ms: f64,
    /// The runtime decoder in this process (the single-example decoder, no C ABI).
    pub in_process_us: f64,
    /// The same decoder through burn's forward for a batch of one (the reference).
    pub burn_us: f64,
    /// Largest |q_goal (runtime) - q_goal (burn's forward)| over the calls, in the slots' units.
    pub max_abs_diff: f64,
    /// The single-example decoder's network alone, its inputs computed beforehand.
    pub network_us: f64,
    /// The same network in PyTorch on one thread, when a Python was given.
    pub torch: Option<TorchReference>,
}

/// `scripts/torch_latent_reference.py`'s figures.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TorchReference {
    pub version: String,
    pub us_per_call: f64,
    /// Largest |PyTorch residual - burn residual| over the calls (residual coordinates).
    pub max_abs_diff: f64,
}

/// Pins the calling process to one CPU (every thread it makes, the plugin's included).
fn pin_to_one_core() {
    // SAFETY: a zeroed cpu_set_t with one bit set, for this process (pid 0).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(0, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// Decode latency through a plugin on one core, beside the in-process decoder
/// rebuilt from the same plugin's payload (the same computation without the C
/// ABI) and beside that decoder through burn's forward (the reference).
pub fn plugin(file: &Path, body: &Path, calls: usize, torch: Option<(&Path, &Path)>) -> anyhow::Result<PluginBenchReport> {
    use crate::plugin::bundle::{unseal, Bundle};
    use crate::plugin::loader::Plugin;
    use crate::plugin::runtime::RuntimeDecoder;
    pin_to_one_core();
    let b = Embodiment::load(body)?;
    let policy = crate::plugin::trust::TrustPolicy::from_config()?;
    let p = Plugin::load(file, &policy)?;
    p.expect_body(&b)?;
    let bytes = std::fs::read(file)?;
    let (library, payload) = unseal(file, &bytes)?;
    // The same plugin without a signature, for the comparison (loaded with unsigned plugins allowed).
    let unsigned_dir = tempfile::tempdir()?;
    let unsigned_file = unsigned_dir.path().join("unsigned.so");
    let unsigned_bytes = crate::plugin::bundle::seal(library, payload);
    std::fs::write(&unsigned_file, &unsigned_bytes)?;
    let check = |b: &[u8]| -> anyhow::Result<f64> {
        let mut best = f64::INFINITY;
        for _ in 0..5 {
            let t = Instant::now();
            std::hint::black_box(crate::plugin::bundle::unseal_signed(file, b)?.signer);
            best = best.min(1e3 * t.elapsed().as_secs_f64());
        }
        Ok(best)
    };
    let (signed_check_ms, unsigned_check_ms) = (check(&bytes)?, check(&unsigned_bytes)?);
    eprintln!("bench plugin: an unsigned copy of the plugin is loaded for the signed / unsigned comparison");
    let unsigned = Plugin::load(&unsigned_file, &crate::plugin::trust::TrustPolicy { allow_unsigned: true, ..policy })?;
    let local = RuntimeDecoder::from_bundle(Bundle::from_bytes(payload)?)?;
    let (template, _) = crate::geometry::Template::load_or_build(&b, &crate::geometry::default_cache_dir())?;
    let sampler = crate::synth::Sampler::new(&b.model, &template);
    let mut sc = crate::synth::Scratch::default();
    let cases: Vec<(Vec<f32>, Vec<f64>)> = (0..calls.max(1) as u64)
        .map(|i| {
            let e = sampler.example(4242, i, &mut sc);
            Ok((local.encode(&e.contacts[..e.k])?, e.q_init))
        })
        .collect::<anyhow::Result<_>>()?;
    let round = |f: &DecodeFn<'_>| -> anyhow::Result<f64> {
        let t = Instant::now();
        for (z, q) in &cases {
            std::hint::black_box(f(z, q)?);
        }
        Ok(t.elapsed().as_secs_f64() * 1e6 / cases.len() as f64)
    };
    let time = |f: &DecodeFn<'_>| -> anyhow::Result<f64> {
        let mut best = f64::INFINITY;
        for _ in 0..3 {
            best = best.min(round(f)?);
        }
        Ok(best)
    };
    // The signed plugin and its unsigned copy: a warm-up round each, then their rounds
    // interleaved, so that the host's slow phases fall on both alike.
    let (signed_fn, unsigned_fn): (&DecodeFn<'_>, &DecodeFn<'_>) = (&|z, q| Ok(p.decode(z, q)?), &|z, q| Ok(unsigned.decode(z, q)?));
    round(signed_fn)?;
    round(unsigned_fn)?;
    let (mut plugin_us, mut unsigned_plugin_us) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..3 {
        plugin_us = plugin_us.min(round(signed_fn)?);
        unsigned_plugin_us = unsigned_plugin_us.min(round(unsigned_fn)?);
    }
    let in_process_us = time(&|z, q| Ok(local.decode(z, q)?))?;
    let burn_us = time(&|z, q| Ok(local.decode_reference(z, q)?))?;
    let mut max_abs_diff = 0.0f64;
    for (z, q) in &cases {
        let (a, b) = (local.decode(z, q)?, local.decode_reference(z, q)?);
        max_abs_diff = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(max_abs_diff, f64::max);
    }
    // The network alone, on inputs computed beforehand (what the PyTorch reference times too).
    let inputs: Vec<_> = cases.iter().map(|(_, q)| local.body_data().decoder_inputs(&[q])).collect();
    let mut network_us = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        for ((z, _), inp) in cases.iter().zip(&inputs) {
            std::hint::black_box(local.kernel().forward(z, inp));
        }
        network_us = network_us.min(t.elapsed().as_secs_f64() * 1e6 / cases.len() as f64);
    }
    let torch = match torch {
        Some((python, script)) => Some(torch_reference(python, script, &payload_model(payload)?, &local, &cases, &inputs)?),
        None => None,
    };
    Ok(PluginBenchReport {
        body: b.model.name.clone(),
        dof: b.model.dof(),
        calls: cases.len(),
        plugin_us,
        unsigned_plugin_us,
        signed_verify_ms: 1e3 * p.verify_seconds,
        unsigned_verify_ms: 1e3 * unsigned.verify_seconds,
        signed_check_ms,
        unsigned_check_ms,
        in_process_us,
        burn_us,
        max_abs_diff,
        network_us,
        torch,
    })
}

/// The decoder weights (safetensors bytes) of a plugin payload.
fn payload_model(payload: &[u8]) -> anyhow::Result<Vec<u8>> {
    Ok(crate::plugin::bundle::Bundle::from_bytes(payload)?.model)
}

/// Runs `scripts/torch_latent_reference.py` on the plugin's weights, the
/// cases' decoder inputs and burn's residuals for them (written to a temporary
/// directory, removed after).
fn torch_reference(
    python: &Path,
    script: &Path,
    model: &[u8],
    decoder: &crate::plugin::runtime::RuntimeDecoder,
    cases: &[(Vec<f32>, Vec<f64>)],
    inputs: &[crate::latent::data::DecoderInputs],
) -> anyhow::Result<TorchReference> {
    let dir = tempfile::tempdir()?;
    std::fs::write(dir.path().join("model.safetensors"), model)?;
    let first = inputs.first().ok_or_else(|| anyhow::anyhow!("no cases to time"))?;
    let n = cases.len();
    let mut residual = Vec::with_capacity(n * first.out_dim);
    for ((z, _), inp) in cases.iter().zip(inputs) {
        residual.extend(decoder.reference_residual(z, inp)?);
    }
    let z: Vec<f32> = cases.iter().flat_map(|(z, _)| z.iter().copied()).collect();
    let mut tensors = vec![("z".to_string(), le_bytes(&z), vec![n, cases[0].0.len()])];
    tensors.extend(decoder_input_tensors("", &inputs.iter().collect::<Vec<_>>()));
    tensors.push(("burn_residual".to_string(), le_bytes(&residual), vec![n, first.out_dim]));
    write_f32_tensors(&dir.path().join("inputs.safetensors"), &tensors)?;
    std::fs::write(dir.path().join("config.json"), serde_json::to_string(&decoder.meta.model.reference_config(first.attention_tokens))?)?;
    let (v, version) = run_torch_reference(python, script, dir.path(), &[])?;
    let num = |k: &str| v.get(k).and_then(|x| x.as_f64()).ok_or_else(|| anyhow::anyhow!("the PyTorch reference's output lacks `{k}`: {v}"));
    Ok(TorchReference { version, us_per_call: num("us_per_call")?, max_abs_diff: num("max_abs_diff")? })
}

/// Runs `script DIR extra...` and returns its last JSON line and the PyTorch version it names.
fn run_torch_reference(python: &Path, script: &Path, dir: &Path, extra: &[&str]) -> anyhow::Result<(serde_json::Value, String)> {
    let o = Command::new(python)
        .arg(script)
        .arg(dir)
        .args(extra)
        .output()
        .map_err(|e| anyhow::anyhow!("cannot run {} {}: {e}", python.display(), script.display()))?;
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        let hint = if err.contains("ModuleNotFoundError") {
            "\n(`bash scripts/python-env.sh torch` installs PyTorch into .venv-torch; pass --python .venv-torch/bin/python)"
        } else {
            ""
        };
        anyhow::bail!("the PyTorch reference failed ({}): {}{hint}", o.status, err.trim());
    }
    let text = String::from_utf8_lossy(&o.stdout);
    let line = text.lines().rev().find(|l| l.trim_start().starts_with('{')).unwrap_or("");
    let v: serde_json::Value = serde_json::from_str(line).map_err(|e| anyhow::anyhow!("the PyTorch reference printed no JSON line ({e}): {text}"))?;
    let version = v.get("torch").and_then(|x| x.as_str()).unwrap_or("?").to_string();
    Ok((v, version))
}

/// f32 values as little-endian bytes (a safetensors payload).
fn le_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The decoder inputs of `inputs`, stacked along the batch, as f32 tensors
/// named `{prefix}tokens`, `{prefix}normals`, ... (the names the PyTorch reference reads).
fn decoder_input_tensors(prefix: &str, inputs: &[&crate::latent::data::DecoderInputs]) -> Vec<(String, Vec<u8>, Vec<usize>)> {
    let Some(first) = inputs.first() else { return Vec::new() };
    let n: usize = inputs.iter().map(|i| i.n).sum();
    let (t, tf) = (first.tokens_per_body, crate::geometry::tokens::TOKEN_FEATURES);
    let cat = |f: &dyn Fn(&crate::latent::data::DecoderInputs) -> &[f32]| -> Vec<u8> { inputs.iter().flat_map(|i| le_bytes(f(i))).collect() };
    vec![
        (format!("{prefix}tokens"), cat(&|i| &i.tokens), vec![n, t, tf]),
        (format!("{prefix}normals"), cat(&|i| &i.token_normals), vec![n, t, 3]),
        (format!("{prefix}tokens_body"), cat(&|i| &i.tokens_body), vec![n, t, tf]),
        (format!("{prefix}base_rotation"), cat(&|i| &i.base_rotation), vec![n, 3, 3]),
        (format!("{prefix}q_norm"), cat(&|i| &i.q_init_norm), vec![n, first.dof]),
        (format!("{prefix}jacobian"), cat(&|i| &i.jacobian), vec![n, 3 * t, first.out_dim]),
    ]
}

/// Writes (name, little-endian f32 bytes, shape) tensors as one safetensors file.
fn write_f32_tensors(path: &Path, tensors: &[(String, Vec<u8>, Vec<usize>)]) -> anyhow::Result<()> {
    use safetensors::tensor::{Dtype, TensorView};
    let views: Vec<(&str, TensorView<'_>)> =
        tensors.iter().map(|(k, b, sh)| Ok((k.as_str(), TensorView::new(Dtype::F32, sh.clone(), b)?))).collect::<anyhow::Result<_>>()?;
    safetensors::serialize_to_file(views, None, path)?;
    Ok(())
}

/// Latency statistics of one kind of policy decision step, milliseconds.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyStats {
    pub count: usize,
    pub mean_ms: f64,
    pub p50_ms: f64,
    pub p99_ms: f64,
}

impl LatencyStats {
    fn of(mut v: Vec<f64>) -> LatencyStats {
        if v.is_empty() {
            return LatencyStats { count: 0, mean_ms: f64::NAN, p50_ms: f64::NAN, p99_ms: f64::NAN };
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
        LatencyStats { count: v.len(), mean_ms: v.iter().sum::<f64>() / v.len() as f64, p50_ms: q(0.5), p99_ms: q(0.99) }
    }
}

/// Policy figures on one thread pool size.
#[derive(Debug, Clone, Serialize)]
pub struct PolicyBenchRun {
    pub threads: usize,
    pub train_steps_per_s: f64,
    /// Decision steps that sample a new chunk (encoder + `num_inference_steps` UNet passes).
    pub resample: LatencyStats,
    /// Decision steps served from the queue of planned targets.
    pub queue_pop: LatencyStats,
}

#[derive(Debug, Clone, Serialize)]
pub struct PolicyBenchReport {
    pub recipe: String,
    pub target_dim: usize,
    pub num_points: usize,
    pub batch_size: usize,
    pub horizon: usize,
    pub n_action_steps: usize,
    pub num_inference_steps: usize,
    pub parameters: usize,
    pub one_core: PolicyBenchRun,
    pub all_cores: PolicyBenchRun,
}

/// Training steps per second with a recipe's model and batch, and the latency
/// of `Policy::act` per decision step (resampling and queue-pop steps apart),
/// on one thread and on all threads, on the synthetic task of
/// `policy::synthetic` (clouds of the recipe's point count, targets of `target_dim`).
pub fn policy(recipe: &crate::policy::PolicyRecipe, target_dim: usize, train_steps: u64, decisions: usize) -> anyhow::Result<PolicyBenchReport> {
    use crate::policy::synthetic::synthetic_episodes;
    use crate::policy::{train::train_policy, PolicyMeta};
    /// Steps before the timed ones (allocation, first-call costs).
    const WARMUP_STEPS: u64 = 2;
    /// Frames per synthetic episode (the paper's rollouts run up to 120 decision steps).
    const FRAMES: usize = 120;
    let mut r = recipe.clone();
    r.train.steps = Some(train_steps.max(1) + WARMUP_STEPS);
    r.train.epochs = None;
    r.train.checkpoint_every = u64::MAX;
    let episodes = synthetic_episodes(8, FRAMES, r.num_points, target_dim, 0);
    let meta = PolicyMeta { target_kind: "latent".into(), target_dim, latent_checkpoint: "bench".into(), task: "synthetic".into() };
    let all = rayon::current_num_threads();
    let mut runs = Vec::new();
    let mut parameters = 0;
    for threads in [1, all] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build()?;
        let out = tempfile::tempdir()?;
        let run = pool.install(|| -> anyhow::Result<PolicyBenchRun> {
            let mut t_start = None;
            let total = r.train.steps.unwrap_or(0) as usize;
            let (mut policy, rep) = train_policy(&episodes, &r, meta.clone(), out.path(), &mut |step, _, _| {
                if step == WARMUP_STEPS as usize {
                    t_start = Some(Instant::now());
                }
            })?;
            let secs = t_start.map(|t| t.elapsed().as_secs_f64()).unwrap_or(rep.seconds);
            let steps_per_s = (total - WARMUP_STEPS as usize) as f64 / secs;
            let (mut resample, mut pop) = (Vec::new(), Vec::new());
            let mut done = 0;
            'outer: for (i, ep) in episodes.iter().cycle().enumerate() {
                policy.reset(i as u64);
                for t in 0..ep.clouds.len() {
                    let fresh = policy.will_resample();
                    let start = Instant::now();
                    std::hint::black_box(policy.act(&ep.clouds[t], &ep.targets[t.max(1) - 1])?);
                    let ms = start.elapsed().as_secs_f64() * 1e3;
                    if fresh {
                        resample.push(ms)
                    } else {
                        pop.push(ms)
                    }
                    done += 1;
                    if done >= decisions {
                        break 'outer;
                    }
                }
            }
            Ok(PolicyBenchRun { threads, train_steps_per_s: steps_per_s, resample: LatencyStats::of(resample), queue_pop: LatencyStats::of(pop) })
        })?;
        if parameters == 0 {
            let p = crate::policy::Policy::load(out.path())?;
            parameters = p.num_params();
        }
        runs.push(run);
    }
    let all_cores = runs.pop().expect("two runs");
    let one_core = runs.pop().expect("two runs");
    Ok(PolicyBenchReport {
        recipe: r.name.clone(),
        target_dim,
        num_points: r.num_points,
        batch_size: r.train.batch_size,
        horizon: r.horizon,
        n_action_steps: r.n_action_steps,
        num_inference_steps: r.diffusion.num_inference_steps,
        parameters,
        one_core,
        all_cores,
    })
}

/// The middle value of `v` (the upper of the two middle ones for an even count).
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}
