//! The `kite` command line: parses arguments, calls one library function per
//! command, and renders the result.

mod cli_progress;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use cli_progress::Progress;
use kite_core::bench;
use kite_core::embodiment::{rotation_to_6d, BaseKind, Embodiment, FLOATING_BASE_DOF};
use nalgebra::{Rotation3, UnitQuaternion};

#[derive(Parser)]
#[command(name = "kite", version, about = "KITE: zero-shot cross-embodiment manipulation toolkit", long_about = None)]
struct Cli {
    /// More log output (-v info, -vv debug). RUST_LOG overrides.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Load a body and print its configuration layout, joints, links and geometry.
    Inspect {
        /// The embodiment YAML (e.g. embodiments/wuji.yaml).
        yaml: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Forward kinematics: world pose of every link at one configuration.
    Fk {
        yaml: PathBuf,
        /// The whole configuration vector, comma-separated, in the layout `kite inspect` shows.
        #[arg(long, allow_hyphen_values = true, conflicts_with_all = ["joint", "base"])]
        q: Option<String>,
        /// Set one joint: NAME=VALUE (radians or metres). Other joints stay at 0 clamped to their limits.
        #[arg(long, value_name = "NAME=VALUE")]
        joint: Vec<String>,
        /// Floating-base pose: x,y,z,roll,pitch,yaw (metres, radians).
        #[arg(long, allow_hyphen_values = true)]
        base: Option<String>,
        /// Only these links (default: all).
        #[arg(long)]
        link: Vec<String>,
        #[arg(long)]
        json: bool,
    },
    /// Build (or load from the cache) a body's surface template, surface graph
    /// and body tokens; print their statistics and write pictures.
    Template {
        yaml: PathBuf,
        /// Output directory (default: out/<body>/template).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Number of template points (default: the YAML's template.points, 1024).
        #[arg(long)]
        points: Option<usize>,
        /// Template seed (default: the YAML's template.seed).
        #[arg(long)]
        seed: Option<u64>,
        /// Rebuild even when a cached template exists.
        #[arg(long)]
        no_cache: bool,
        #[arg(long)]
        json: bool,
    },
    /// Synthesize intent/configuration pairs from kinematics alone (appendix A.1.1).
    Synth {
        #[arg(required_unless_present = "verify")]
        yaml: Option<PathBuf>,
        /// Number of pairs.
        #[arg(short = 'n', long, required_unless_present = "verify")]
        n: Option<u64>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output directory (shards + manifest.json).
        #[arg(short, long, required_unless_present = "verify")]
        out: Option<PathBuf>,
        /// Instead: check a dataset directory (every shard's SHA-256 and size
        /// against manifest.json); the first bad shard is named, exit 2.
        #[arg(long, value_name = "DIR", conflicts_with_all = ["yaml", "n", "out", "preview"])]
        verify: Option<PathBuf>,
        /// Examples per shard.
        #[arg(long, default_value_t = kite_core::synth::store::DEFAULT_SHARD_SIZE)]
        shard_size: usize,
        /// Also write preview.png with the first K examples.
        #[arg(long, value_name = "K")]
        preview: Option<usize>,
        /// Replace a dataset already in --out (refused otherwise).
        #[arg(long)]
        force: bool,
    },
    /// Train the shared latent space (psi and every body's decoder) on a family of bodies.
    TrainLatent {
        /// Recipe YAML (default: the embedded recipes/default.yaml).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Output directory (checkpoint/, metrics.jsonl, curves.png, eval.json).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Continue an interrupted run in --out from its last checkpoint.
        #[arg(long, conflicts_with = "extend")]
        resume: bool,
        /// Replace a training run already in --out (its checkpoint, metrics and
        /// curves); without it, or --resume, such a directory is refused.
        #[arg(long, conflicts_with = "resume")]
        force: bool,
        /// Warm-start from this checkpoint directory and add --add bodies to its family.
        #[arg(long, requires = "add")]
        extend: Option<PathBuf>,
        /// Embodiment YAML(s) joining the family (with --extend).
        #[arg(long)]
        add: Vec<PathBuf>,
        /// Override the recipe's number of steps.
        #[arg(long)]
        steps: Option<u64>,
        /// Skip the evaluation after training.
        #[arg(long)]
        no_eval: bool,
    },
    /// Evaluate a checkpoint's decoders on held-out synthesized pairs, beside q_init and IK.
    EvalDecoder {
        /// Checkpoint directory (<train out>/checkpoint).
        checkpoint: PathBuf,
        #[arg(long)]
        examples: Option<usize>,
        /// Pairs per body for the (slower) IK reference.
        #[arg(long, default_value_t = 200)]
        ik_examples: usize,
        /// Applications of the iterated decoder measured beside the single
        /// application (the runtime's default; 1 is the paper's form).
        #[arg(long, default_value_t = kite_core::latent::eval::DEFAULT_DECODER_ITERATIONS)]
        iterations: usize,
        #[arg(long)]
        json: bool,
    },
    /// The main job: from a body's YAML to a plugin decoder (template, synthesis,
    /// shared latent space trained or extended, evaluation, plugin), with a report.
    Onboard {
        /// The embodiment YAML (e.g. embodiments/wuji.yaml).
        yaml: PathBuf,
        /// Recipe YAML (default: the embedded recipes/default.yaml).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Report and plugin directory (default: out/onboard/<body>).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Where latent checkpoints live (<root>/<recipe>, <root>/<recipe>+<body>).
        #[arg(long, default_value = "out/latent")]
        latent_root: PathBuf,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Inspect and run plugin decoders (the files `kite onboard` emits).
    Plugin {
        #[command(subcommand)]
        which: PluginCmd,
    },
    /// Decode held-out synthesized pairs in-process from a latent checkpoint (the reference a plugin must match).
    Decode {
        /// Latent checkpoint directory.
        #[arg(long)]
        latent: PathBuf,
        /// The body's YAML.
        #[arg(long)]
        body: PathBuf,
        /// Pairs to decode, in [1, 100000].
        #[arg(long, default_value_t = 10, value_parser = decode_examples)]
        examples: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Record scripted source demonstrations of a task in MuJoCo (or kinematically for MANO) to MCAP.
    Demo {
        /// Task YAML (tasks/cube_pick.yaml, tasks/keyboard_press.yaml, tasks/bottle_pump.yaml).
        #[arg(long)]
        task: PathBuf,
        /// Source body: robotiq_2f85 (cube), wuji or human (keyboard, bottle).
        #[arg(long)]
        source: String,
        #[arg(long, default_value_t = 10)]
        episodes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output MCAP (Foxglove opens it).
        #[arg(short, long)]
        out: PathBuf,
        /// Where an episode ends: script (the source's whole scripted program; its
        /// success is whether the task's detector fired) or success (the frame the
        /// detector fires).
        #[arg(long, value_enum, default_value_t = kite_core::sim::demos::DemoEnd::Script)]
        end: kite_core::sim::demos::DemoEnd,
    },
    /// Label demonstrations with latent intents: contact extraction (appendix A.2.1), then z_t = psi(c_t).
    Label {
        /// Demonstrations recorded by `kite demo` (MCAP).
        #[arg(long)]
        demos: PathBuf,
        /// The latent checkpoint directory whose psi labels them (e.g. out/latent/default/checkpoint).
        #[arg(long)]
        latent: PathBuf,
        /// The task YAML (default: tasks/<the demonstrations' task>.yaml).
        #[arg(long)]
        task: Option<PathBuf>,
        /// Output file (default: beside the demonstrations, <demos>.labels.safetensors).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// What the contact scores are measured against: the object's geometry in the
        /// task scene at the recorded object state, or the recorded camera clouds
        /// (where the body hides the object it touches).
        #[arg(long, value_enum, default_value_t = kite_core::contact::labels::ContactSource::Geometry)]
        contact_source: kite_core::contact::labels::ContactSource,
        /// How many contact slots a trajectory gets: mean (the paper's mean component
        /// count), max (the largest per-frame count), kmax (always 6).
        #[arg(long, value_enum, default_value_t = kite_core::contact::SlotRule::default())]
        slot_rule: kite_core::contact::SlotRule,
    },
    /// Transfer evaluation in MuJoCo (paper Table 1): held-out source demonstrations drive a target body.
    ///
    /// One cell (--task, --source, --target) or the nine cells of Table 1 (--table).
    /// Writes <out>/<mode>/<table>.md, .csv, .png and one JSON per cell.
    Eval {
        /// oracle: the source demonstration's own latent intents drive the target's decoder;
        /// full / no-latent: a trained policy's intents. The ceiling ladder's rungs below the
        /// decoder (self cells only): replay-commanded (the source's recorded commands),
        /// replay-measured (its measured configurations), labelled-ik (IK landing the labels'
        /// own template points on their requested contacts, no learnt decoder).
        #[arg(long, default_value = "oracle")]
        mode: String,
        /// The ceiling ladder of one cell: replay-commanded, replay-measured and labelled-ik
        /// (self cells), oracle and full (when its policy exists), side by side ->
        /// <out>/ladder/<cell>.md, .csv, .png. The replays run without the press.
        /// With --table (and --self): every cell's ladder and one table of all of them
        /// -> <out>/ladder/table.md, .csv, .png.
        #[arg(long, conflicts_with_all = ["picture", "init_robustness", "sufficiency"])]
        ladder: bool,
        #[command(flatten)]
        press: PressArgs,
        /// Contact slots of the held-out labels: mean (the paper's rule), max or kmax (see `kite label --help`).
        #[arg(long, value_enum, default_value_t = kite_core::contact::SlotRule::default())]
        slot_rule: kite_core::contact::SlotRule,
        /// Task name (cube_pick, keyboard_press, bottle_pump) for one cell.
        #[arg(long, requires_all = ["source", "target"])]
        task: Option<String>,
        #[arg(long)]
        source: Option<String>,
        /// The target body: a name (`embodiments/<name>.yaml` beside the tasks) or
        /// the path of any body YAML (`path/to/new_hand.yaml`); a body the task does
        /// not list starts at its own `start:` pose, else at one derived from it.
        #[arg(long)]
        target: Option<String>,
        /// All nine cells of Table 1.
        #[arg(long, conflicts_with = "task")]
        table: bool,
        /// Also each source as its own target (the sanity ceiling).
        #[arg(long = "self")]
        self_cells: bool,
        /// Held-out source episodes per cell.
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// The latent checkpoint directory (its family must hold every target). Left
        /// at the default, a target onboarded into another checkpoint (`kite onboard`,
        /// recorded in out/registry.json) is evaluated on that one.
        #[arg(long, default_value = DEFAULT_EVAL_LATENT)]
        latent: PathBuf,
        #[arg(long, default_value = "tasks")]
        tasks: PathBuf,
        #[arg(long, default_value = "out/eval")]
        out: PathBuf,
        /// Record every rollout to MCAP beside the table.
        #[arg(long)]
        record: bool,
        /// Keep cells already measured (their <cell>.json in this mode, with the same
        /// latent checkpoint, episode count and decoder iterations, written after the
        /// policy) instead of rolling them out again; delete a cell's JSON to rerun it.
        /// With --sufficiency: keep points measured with the same settings.
        #[arg(long)]
        reuse: bool,
        /// Decoder applications per control step, q <- g(z, q) (1: the paper's q_{t+1} = g(z_t, q_t)).
        #[arg(long, default_value_t = kite_core::runtime::DEFAULT_DECODER_ITERATIONS)]
        decoder_iterations: usize,
        /// Modes full and no-latent: policies are <policy-root>/<task>/<latent|contact-slots>/.
        #[arg(long, default_value = "out/policy")]
        policy_root: PathBuf,
        /// Oracle, one cell: instead of the evaluation, draw held-out episode N's rollout (PNG) where it ends.
        #[arg(long, value_name = "N", requires = "task")]
        picture: Option<usize>,
        /// With --picture: draw decision step S instead.
        #[arg(long, value_name = "S", requires = "picture")]
        picture_step: Option<usize>,
        /// Oracle: the initialization-robustness table (paper Sec. 4.4): the cell's
        /// intents from five perturbed starting poses of the target (base; 5 cm, 30 deg;
        /// 20 cm, 60 deg; flipped 180 deg; 30 cm shift). Without --task: keyboard_press wuji -> wuji.
        #[arg(long, conflicts_with_all = ["table", "self_cells", "picture"])]
        init_robustness: bool,
        /// Oracle: the kinematics-sufficiency curve (paper Sec. 4.4): N_demo target
        /// demonstrations (scripted, recorded here) added to the target's decoder
        /// training, one fine-tuned checkpoint and one Oracle evaluation per N_demo.
        /// Without --task: bottle_pump wuji -> allegro, as in the paper.
        #[arg(long, conflicts_with_all = ["table", "self_cells", "picture", "init_robustness"])]
        sufficiency: bool,
        /// With --sufficiency: the N_demo values, comma-separated (e.g. 0,10,50,200).
        #[arg(long, value_delimiter = ',', default_values_t = kite_core::eval::sufficiency::PAPER_N_DEMO, requires = "sufficiency")]
        n_demo: Vec<usize>,
        /// With --sufficiency: fine-tuning steps per N_demo (every other training setting is the base checkpoint's recipe).
        #[arg(long, default_value_t = kite_core::eval::sufficiency::DEFAULT_FINETUNE_STEPS, requires = "sufficiency")]
        finetune_steps: u64,
        /// With --sufficiency: the share of the target's training batch taken from demonstration pairs.
        #[arg(long, default_value_t = kite_core::eval::sufficiency::DEFAULT_DEMO_FRACTION, requires = "sufficiency")]
        demo_fraction: f64,
    },
    /// Train the latent policy pi for a task from source demonstrations, on the current Z (paper Sec. 3.4).
    ///
    /// Labels the demonstrations with the latent checkpoint's psi (contact extraction,
    /// appendix A.2.1) and trains the iDP3-style policy on (o_t, z_{t-1}, z_t). Run it
    /// again after `kite onboard` changed the latent space.
    RetargetPolicy {
        /// Task YAML (tasks/cube_pick.yaml, ...).
        #[arg(long)]
        task: PathBuf,
        /// Source demonstrations recorded by `kite demo` (MCAP).
        #[arg(long)]
        demos: PathBuf,
        #[arg(long, default_value = "out/latent/default/checkpoint")]
        latent: PathBuf,
        /// Policy recipe (default: the embedded recipes/policy/default.yaml).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// latent (KITE) or contact-slots (the w/o-Latent ablation, appendix B.2).
        #[arg(long, default_value = "latent")]
        target: String,
        /// Output checkpoint directory (default out/policy/<task>/<target>).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Continue an interrupted training in the output directory from its last
        /// periodic checkpoint (the same recipe and demonstrations; refused otherwise).
        #[arg(long)]
        resume: bool,
    },
    /// Scripted source success over many episodes (no recording), for every (task, source) pair or one.
    DemoRates {
        #[arg(long, default_value_t = 800)]
        episodes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Only this task (name, e.g. cube_pick).
        #[arg(long)]
        task: Option<String>,
    },
    /// Run the closed loop (intent source -> decoder plugin -> body) on MuJoCo or the Wuji hand.
    Run {
        /// The body to drive: a MuJoCo task scene, or the physical Wuji hand.
        #[arg(long, value_enum)]
        backend: RunBackend,
        /// The driven body's decoder plugin (`kite onboard`'s output).
        #[arg(long)]
        plugin: PathBuf,
        /// Task file (required for mujoco; for wuji: control period, points, default mount pose).
        #[arg(long)]
        task: Option<PathBuf>,
        #[arg(long, default_value_t = 1)]
        episodes: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Decision steps per episode at most (default: the task's max_steps, else 120).
        #[arg(long)]
        max_steps: Option<usize>,
        /// Record every step to an MCAP file (Foxglove).
        #[arg(long, value_name = "OUT.mcap")]
        record: Option<PathBuf>,
        /// A trained policy checkpoint (`kite retarget-policy`).
        #[arg(long, value_name = "CHECKPOINT", conflicts_with_all = ["intents", "dev_zero_intent"], requires = "latent")]
        policy: Option<PathBuf>,
        /// With --policy: the latent checkpoint the policy and the plugin belong to.
        #[arg(long, value_name = "CHECKPOINT")]
        latent: Option<PathBuf>,
        /// Recorded oracle intent labels (`kite label`); run with the demonstrations' --seed.
        #[arg(long, value_name = "LABELS", conflicts_with = "dev_zero_intent")]
        intents: Option<PathBuf>,
        /// Development: the zero intent at every step (exercises the loop without a policy).
        #[arg(long, hide = true)]
        dev_zero_intent: bool,
        /// Decoder applications per control step, q <- g(z, q) (1: the paper's q_{t+1} = g(z_t, q_t)).
        #[arg(long, default_value_t = kite_core::runtime::DEFAULT_DECODER_ITERATIONS)]
        decoder_iterations: usize,
        #[command(flatten)]
        press: PressArgs,
        /// Wuji: use the in-process simulated hand instead of USB.
        #[arg(long)]
        fake: bool,
        /// Wuji: USB serial number of the hand (when several are plugged in).
        #[arg(long)]
        serial: Option<String>,
        /// Wuji: the body YAML.
        #[arg(long, default_value = kite_core::runtime::run::DEFAULT_WUJI_BODY)]
        body: PathBuf,
        /// Wuji: the deployment calibration (hand base and camera poses; docs/wuji-hardware.md).
        #[arg(long)]
        calibration: Option<PathBuf>,
        /// Wuji: a recorded object-only point cloud (JSON or .xyz, camera frame) standing in for the camera.
        #[arg(long)]
        cloud: Option<PathBuf>,
        /// Development only: also load a plugin that is unsigned or signed by a key
        /// outside the trust store (a loud warning is printed).
        #[arg(long)]
        allow_unsigned: bool,
    },
    /// Bring-up of the physical Wuji hand (or its simulated device with --fake).
    Hand {
        #[command(subcommand)]
        which: HandCmd,
        /// Use the in-process simulated hand instead of USB.
        #[arg(long, global = true)]
        fake: bool,
        /// USB serial number of the hand (when several are plugged in).
        #[arg(long, global = true)]
        serial: Option<String>,
        /// The body whose joint limits the safety layer intersects with the device's.
        #[arg(long, global = true, default_value = "embodiments/wuji.yaml")]
        body: PathBuf,
        /// With --fake: inject a fault at a time after the start, to rehearse it
        /// without hardware: disconnect@2s, silent@1s (the device stops answering),
        /// error-bit@1.5s[:JOINT:BIT] (default joint 0, bit 7: transmission slip),
        /// late@1s (the control loop stops commanding; `bench` only). Repeatable.
        #[arg(long, global = true, value_name = "KIND@TIME")]
        fault: Vec<kite_wuji::fake::TimedFault>,
    },
    /// Benchmarks, each beside a reference measured in the same run.
    Bench {
        #[command(subcommand)]
        which: BenchCmd,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum RunBackend {
    Mujoco,
    Wuji,
}

#[derive(Subcommand)]
enum HandCmd {
    /// Firmware, features, serial number, voltage, temperatures, decoded joint errors.
    Status,
    /// The safety limits (factory-calibrated limits intersected with the body's), radians.
    Limits,
    /// Drive every joint to 0 rad (clamped into the limits) at the velocity limit.
    Home {
        /// Give up (and disable the hand) after this many seconds, in (0, 3600].
        #[arg(long, default_value = "10", value_parser = hand_seconds)]
        timeout_s: std::time::Duration,
    },
    /// Control-loop timing at a rate: missed deadlines and jitter. The safety
    /// layer intersects the device's limits with --body's.
    Bench {
        /// Control rate, Hz, in [1, 1000] (the device's own cycle is 1 kHz).
        #[arg(long, default_value_t = 100.0, value_parser = hand_rate_hz)]
        rate_hz: f64,
        /// Length of the run, seconds, in (0, 3600].
        #[arg(long, default_value = "2", value_parser = hand_seconds)]
        seconds: std::time::Duration,
    },
}

#[derive(Subcommand)]
enum PluginCmd {
    /// Print a plugin's metadata, read through its C ABI.
    Info {
        file: PathBuf,
        /// Also check that the plugin was built for this body.
        #[arg(long)]
        body: Option<PathBuf>,
        #[arg(long)]
        json: bool,
        /// Development only: also load a plugin that is unsigned or signed by a key
        /// outside the trust store (a loud warning is printed).
        #[arg(long)]
        allow_unsigned: bool,
    },
    /// Decode held-out synthesized pairs of the body through the plugin (JSON: z and q per pair).
    Decode {
        file: PathBuf,
        /// The body being driven (the plugin must be built for it).
        #[arg(long)]
        body: PathBuf,
        /// Pairs to decode, in [1, 100000].
        #[arg(long, default_value_t = 10, value_parser = decode_examples)]
        examples: usize,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Development only: also load a plugin that is unsigned or signed by a key
        /// outside the trust store (a loud warning is printed).
        #[arg(long)]
        allow_unsigned: bool,
    },
    /// The trust store: the public keys whose plugins `kite` loads (KITE_CONFIG_DIR,
    /// else ~/.config/kite: `trusted-keys`; this machine's key is added when created).
    Trust {
        #[command(subcommand)]
        which: TrustCmd,
    },
}

#[derive(Subcommand)]
enum TrustCmd {
    /// Trust a public key (64 hex digits), or the key that signed a plugin file.
    Add {
        /// A public key, or a plugin file whose signer to trust.
        key_or_plugin: String,
        /// What to call the key in `trust list` (default: the plugin's body and file, or "added by hand").
        #[arg(long)]
        label: Option<String>,
    },
    /// List the trusted keys, this machine's own marked.
    List,
    /// Stop trusting a key (64 hex digits).
    Remove { key: String },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// MuJoCo steps per second per task and body, point clouds per second, and demonstrations per minute.
    Sim {
        #[arg(long, default_value_t = 20_000)]
        steps: usize,
        #[arg(long, default_value_t = 20)]
        demos: usize,
    },
    /// Decode latency through a plugin on one core, beside the in-process decoder and burn's forward (the reference) in the same run.
    Plugin {
        file: PathBuf,
        #[arg(long)]
        body: PathBuf,
        #[arg(long, default_value_t = 200)]
        calls: usize,
        /// A Python with PyTorch (`scripts/python-env.sh torch` makes .venv-torch/bin/python): also time
        /// the same network in PyTorch on one CPU thread, on the same weights and inputs.
        #[arg(long)]
        python: Option<PathBuf>,
        #[arg(long, default_value = "scripts/torch_latent_reference.py")]
        reference_script: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Latent-space training steps per second and the decoder's latency for one (z, q) on one thread, beside burn's forward (the reference).
    Latent {
        /// Recipe YAML (default: the embedded default recipe).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Timed training steps.
        #[arg(long, default_value_t = 30)]
        steps: u64,
        /// A Python with PyTorch (`scripts/python-env.sh torch` makes .venv-torch/bin/python): also
        /// time training steps of the same networks in PyTorch, on the same weights and batches.
        #[arg(long)]
        python: Option<PathBuf>,
        #[arg(long, default_value = "scripts/torch_latent_reference.py")]
        reference_script: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Latent-policy training steps per second and `Policy::act` latency per decision step
    /// (resampling and queue-pop steps apart), on one core and on all cores.
    Policy {
        /// Policy recipe YAML (default: the embedded recipes/policy/default.yaml).
        #[arg(long)]
        recipe: Option<PathBuf>,
        /// Length of the target vector (the default latent recipe's z_dim is 96).
        #[arg(long, default_value_t = 96)]
        target_dim: usize,
        /// Timed training steps per thread count.
        #[arg(long, default_value_t = 10)]
        steps: u64,
        /// Timed decision steps per thread count.
        #[arg(long, default_value_t = 1500)]
        decisions: usize,
        #[arg(long)]
        json: bool,
    },
    /// Synthesis of N pairs (default 10^6 Wuji), in memory and written to shards,
    /// beside a batched NumPy implementation of the same sampler when --python is given.
    Synth {
        #[arg(long, default_value = "embodiments/wuji.yaml")]
        body: PathBuf,
        #[arg(long, default_value_t = 1_000_000)]
        n: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Timed in-memory runs of the NumPy reference, and 5 times as many of KITE (each
        /// about 1/15 as long, so more exposed to the host's noise); the ratio is of medians.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Where the timed run writes its shards (default: a temp directory, removed after).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        python: Option<PathBuf>,
        #[arg(long, default_value = "scripts/synth_reference.py")]
        reference_script: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Batched FK rate (configurations/s), one thread and all threads, f64 and f32,
    /// beside pinocchio on the same URDF when --python is given.
    Fk {
        #[arg(long, default_value = "embodiments/wuji.yaml")]
        body: PathBuf,
        #[arg(long, default_value_t = 200_000)]
        n: usize,
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// A Python with pinocchio installed (scripts/python-env.sh makes .venv/bin/python).
        #[arg(long)]
        python: Option<PathBuf>,
        #[arg(long, default_value = "scripts/pinocchio_fk_bench.py")]
        reference_script: PathBuf,
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    // Behave like other command-line tools when the reader of stdout goes away (`kite ... | head`).
    // SAFETY: restoring the default SIGPIPE disposition before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let level = match cli.verbose {
        0 => "warn",
        1 => "info",
        _ => "debug",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).init();
    match run(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// A body named on the command line by its YAML path (anything ending in
/// `.yaml`/`.yml` or holding a `/`) is loaded (its errors come before any work)
/// and registered for this process; the rest of the command then names it.
fn body_arg(arg: &str) -> Result<String> {
    let looks_like_path = arg.ends_with(".yaml") || arg.ends_with(".yml") || arg.contains('/');
    if !looks_like_path {
        return Ok(arg.to_string());
    }
    Ok(kite_core::sim::task::register_body_file(Path::new(arg))?)
}

/// The default latent checkpoint of `kite eval` (`--latent`).
const DEFAULT_EVAL_LATENT: &str = "out/latent/default/checkpoint";

/// Where `kite eval` finds body `name`'s decoder when `--latent` is left at its
/// default and that checkpoint's family lacks the body: the checkpoint the body
/// was onboarded into, from the registry of onboarded bodies.
fn onboarded_checkpoint(name: &str, latent: &Path) -> Option<PathBuf> {
    if latent != Path::new(DEFAULT_EVAL_LATENT) {
        return None;
    }
    let in_default = kite_core::latent::train::Checkpoint::read_info(latent).map(|i| i.family.iter().any(|m| m.name == name)).unwrap_or(false);
    if in_default {
        return None;
    }
    let entry = kite_core::registry::lookup(&kite_core::registry::default_path(), name)?;
    let ck = entry.checkpoint;
    ck.join("checkpoint.json").exists().then_some(ck)
}

fn run(mut cmd: Cmd) -> Result<()> {
    // Held until the command ends: the evaluation's output folder is this run's alone.
    let _out_lock = match &cmd {
        Cmd::Eval { out, .. } => Some(kite_core::eval::claim_output(out)?),
        _ => None,
    };
    if let Cmd::Eval { target: Some(t), latent, .. } = &mut cmd {
        *t = body_arg(t)?;
        if let Some(onboarded) = onboarded_checkpoint(t, latent) {
            eprintln!("{t}: not in {}'s family; using the checkpoint it was onboarded into, {}", latent.display(), onboarded.display());
            *latent = onboarded;
        }
    }
    match cmd {
        Cmd::Inspect { yaml, json } => inspect(&yaml, json),
        Cmd::Fk { yaml, q, joint, base, link, json } => fk(&yaml, q, &joint, base, &link, json),
        Cmd::Template { yaml, out, points, seed, no_cache, json } => cli_template(&yaml, out, points, seed, no_cache, json),
        Cmd::Synth { verify: Some(dir), .. } => cli_verify_dataset(&dir),
        Cmd::Synth { yaml: Some(yaml), n: Some(n), seed, out: Some(out), shard_size, preview, verify: None, force } => {
            cli_synth(&yaml, n, seed, &out, shard_size, preview, force)
        }
        Cmd::Synth { .. } => unreachable!("clap requires YAML, -n and -o without --verify"),
        Cmd::TrainLatent { recipe, out, resume, force, extend, add, steps, no_eval } => cli_train(recipe, out, resume, force, extend, add, steps, no_eval),
        Cmd::EvalDecoder { checkpoint, examples, ik_examples, iterations, json } => cli_eval(&checkpoint, examples, ik_examples, iterations, json),
        Cmd::Demo { task, source, episodes, seed, out, end } => {
            let pb = progress_bar(episodes as u64, "episodes");
            let st = kite_core::sim::demos::record(&task, &source, episodes, seed, end, &out, None, &mut |done, _, ok| {
                pb.set_position(done as u64);
                pb.set_message(format!("{ok} ok"));
            })?;
            pb.finish_and_clear();
            println!(
                "{}: {} episodes of {source}, {} successful ({:.1}%), {} frames, {:.1} s ({:.1} demos/min) -> {}",
                task.display(),
                st.episodes,
                st.successes,
                100.0 * st.successes as f64 / st.episodes.max(1) as f64,
                st.frames,
                st.wall_s,
                60.0 * st.episodes as f64 / st.wall_s,
                out.display()
            );
            Ok(())
        }
        Cmd::Label { demos, latent, task, out, contact_source, slot_rule } => cli_label(&demos, &latent, task.as_deref(), out, contact_source, slot_rule),
        Cmd::Eval {
            task: Some(task),
            source: Some(source),
            target: Some(target),
            episodes,
            latent,
            tasks,
            out,
            decoder_iterations,
            picture: Some(n),
            picture_step,
            press,
            slot_rule,
            ..
        } => {
            let press = press.settings(press_readable_by_checkpoint(&latent))?;
            let task_path = tasks.join(format!("{task}.yaml"));
            let (labels, _) = kite_core::eval::held_out_labels(&task_path, &source, episodes, &latent, slot_rule, &out, &mut |_, _, _| {})?;
            let png = out.join("oracle").join(format!("{task}_{source}_{target}_episode{n}.png"));
            let step = kite_core::eval::oracle_picture(&task_path, &target, &labels, n, &latent, decoder_iterations, press, picture_step, &png)?;
            println!("episode {n} at step {step} -> {}", png.display());
            Ok(())
        }
        Cmd::Eval {
            mode,
            task,
            source,
            target,
            episodes,
            latent,
            tasks,
            out,
            reuse,
            decoder_iterations,
            sufficiency: true,
            n_demo,
            finetune_steps,
            demo_fraction,
            press,
            ..
        } => {
            use kite_core::eval::sufficiency::{self, Stage, SufficiencyOptions};
            let press = press.settings(press_readable_by_checkpoint(&latent))?;
            let (task, source, target) = oracle_study_cell("--sufficiency", &mode, task, source, target, ["bottle_pump", "wuji", "allegro"])?;
            let task_path = tasks.join(format!("{task}.yaml"));
            let opts = SufficiencyOptions {
                task_path: &task_path,
                source: &source,
                target: &target,
                n_demo: &n_demo,
                episodes,
                latent: &latent,
                steps: finetune_steps,
                demo_fraction,
                decoder_iterations,
                press,
                out: &out,
                reuse,
            };
            let pb = progress_bar(1, "sufficiency");
            let start = std::time::Instant::now();
            let (points, stem) = sufficiency::run(&opts, &mut |s| match s {
                Stage::TargetDemos { done, total } => {
                    pb.set_length(total as u64);
                    pb.set_position(done as u64);
                    pb.set_message(format!("{target} demonstrations"));
                }
                Stage::Training { n_demo, step, steps } => {
                    pb.set_length(steps);
                    pb.set_position(step);
                    pb.set_message(format!("N_demo {n_demo}: fine-tuning"));
                }
                Stage::Rollouts { n_demo, done, total, successes } => {
                    pb.set_length(total as u64);
                    pb.set_position(done as u64);
                    pb.set_message(format!("N_demo {n_demo}: rollouts, {successes} ok"));
                }
                Stage::Done(p) => pb.suspend(|| {
                    println!(
                        "N_demo {}: {} pairs, {:.0}% ({}/{}), fine-tuned in {:.0} s",
                        p.n_demo,
                        p.pairs,
                        p.result.success_pct(),
                        p.result.successes(),
                        p.result.episodes.len(),
                        p.finetune_s
                    )
                }),
            })?;
            pb.finish_and_clear();
            print!("{}", sufficiency::markdown(&points));
            println!("{} points in {:.1} s -> {}.md, .csv, .png, .json", points.len(), start.elapsed().as_secs_f64(), stem.display());
            Ok(())
        }
        Cmd::Eval { mode, task, source, target, episodes, latent, tasks, out, decoder_iterations, init_robustness: true, press, slot_rule, .. } => {
            let press = press.settings(press_readable_by_checkpoint(&latent))?;
            let (task, source, target) = oracle_study_cell("--init-robustness", &mode, task, source, target, ["keyboard_press", "wuji", "wuji"])?;
            let task_path = tasks.join(format!("{task}.yaml"));
            let pb = progress_bar(episodes as u64, "episodes");
            let what = format!("{task} {source}: source demonstrations");
            let (labels, _) = kite_core::eval::held_out_labels(&task_path, &source, episodes, &latent, slot_rule, &out, &mut |d, t, ok| {
                pb.set_length(t as u64);
                pb.set_position(d as u64);
                pb.set_message(format!("{what}: {ok} ok"));
            })?;
            let start = std::time::Instant::now();
            let rows = kite_core::eval::robustness::PAPER_INIT_ROWS;
            let (results, stem) = kite_core::eval::init_robustness(
                &task_path,
                &target,
                &labels,
                &latent,
                decoder_iterations,
                press,
                &rows,
                &out,
                &mut |i, n, what, done, total, ok| {
                    pb.set_length(total as u64);
                    pb.set_position(done as u64);
                    pb.set_message(format!("[{}/{n}] {what}: {ok} ok", i + 1));
                },
            )?;
            pb.finish_and_clear();
            print!("{}", kite_core::eval::robustness::markdown(&results));
            println!("{} rows in {:.1} s -> {}.md, .csv, .png, .json", results.len(), start.elapsed().as_secs_f64(), stem.display());
            Ok(())
        }
        Cmd::Eval {
            task,
            source,
            target,
            table,
            self_cells,
            episodes,
            latent,
            tasks,
            out,
            record,
            reuse,
            decoder_iterations,
            policy_root,
            ladder: true,
            press,
            slot_rule,
            ..
        } => {
            use kite_core::eval::table::{cells as cell_list, Cell, SELF_CELLS, TABLE1};
            let press = press.settings(press_readable_by_checkpoint(&latent))?;
            let mut cells: Vec<Cell> = match (task, source, target) {
                (Some(t), Some(s), Some(g)) => vec![Cell::new(&t, &s, &g)],
                _ if table => cell_list(&TABLE1),
                _ if self_cells => Vec::new(),
                _ => bail!("--ladder takes one cell (--task T --source S --target E) or --table (and --self)"),
            };
            if self_cells {
                cells.extend(cell_list(&SELF_CELLS));
            }
            let mut all = Vec::new();
            for c in &cells {
                all.push(cli_eval_ladder(
                    &c.task,
                    &c.source,
                    &c.target,
                    episodes,
                    &latent,
                    &tasks,
                    &out,
                    record,
                    reuse,
                    decoder_iterations,
                    press,
                    slot_rule,
                    &policy_root,
                )?);
            }
            if all.len() > 1 {
                let dir = out.join("ladder");
                kite_core::eval::table::write_ladder_table(&dir, "table", &all)?;
                print!("{}", kite_core::eval::table::ladder_table_markdown(&all));
                println!("-> {}/table.md, .csv, .png", dir.display());
            }
            Ok(())
        }
        Cmd::Eval {
            mode,
            task,
            source,
            target,
            table,
            self_cells,
            episodes,
            latent,
            tasks,
            out,
            record,
            reuse,
            decoder_iterations,
            policy_root,
            press,
            slot_rule,
            ..
        } => {
            let press = press.settings(press_readable_by_checkpoint(&latent))?;
            cli_eval_transfer(
                &mode,
                task,
                source,
                target,
                table,
                self_cells,
                episodes,
                &latent,
                &tasks,
                &out,
                record,
                reuse,
                decoder_iterations,
                press,
                slot_rule,
                &policy_root,
            )
        }
        Cmd::RetargetPolicy { task, demos, latent, recipe, target, out, resume } => {
            cli_retarget(&task, &demos, &latent, recipe.as_deref(), &target, out, resume)
        }
        Cmd::DemoRates { episodes, seed, task } => {
            for (t, s) in kite_core::sim::scripted::SCRIPTED_SOURCES {
                if task.as_deref().is_some_and(|x| x != *t) {
                    continue;
                }
                let tk = kite_core::sim::Task::load(std::path::Path::new(&format!("tasks/{t}.yaml")))?;
                let start = std::time::Instant::now();
                let ok = kite_core::sim::demos::evaluate_scripted(&tk, s, episodes, seed)?;
                let n = ok.iter().filter(|v| **v).count();
                println!(
                    "{t:<15} {s:<13} {n}/{episodes} = {:.2}% ({:.1} s; target at least 95%)",
                    100.0 * n as f64 / episodes.max(1) as f64,
                    start.elapsed().as_secs_f64()
                );
            }
            Ok(())
        }
        Cmd::Bench { which: BenchCmd::Sim { steps, demos } } => {
            for t in ["cube_pick", "keyboard_press", "bottle_pump"] {
                let tk = kite_core::sim::Task::load(std::path::Path::new(&format!("tasks/{t}.yaml")))?;
                for b in ["robotiq_2f85", "barrett", "allegro", "wuji", "robotiq_stick"] {
                    let r = kite_core::sim::demos::bench_steps(&tk, b, steps, 50)?;
                    println!("{t:15} {b:14} {:8.0} steps/s ({:5.1}x real time), {:6.1} point clouds/s", r.steps_per_s, r.realtime_factor, r.observations_per_s);
                }
            }
            for (t, s) in kite_core::sim::scripted::SCRIPTED_SOURCES {
                let dir = tempfile::tempdir()?;
                let st = kite_core::sim::demos::record(
                    std::path::Path::new(&format!("tasks/{t}.yaml")),
                    s,
                    demos,
                    0,
                    Default::default(),
                    &dir.path().join("d.mcap"),
                    None,
                    &mut |_, _, _| {},
                )?;
                println!(
                    "{t} / {s}: {} demos ({} frames) in {:.1} s = {:.1} demos/min, {}/{} successful",
                    st.episodes,
                    st.frames,
                    st.wall_s,
                    60.0 * st.episodes as f64 / st.wall_s,
                    st.successes,
                    st.episodes
                );
            }
            Ok(())
        }
        Cmd::Hand { which, fake, serial, body, fault } => cli_hand(which, fake, serial, &body, &fault),
        Cmd::Run {
            backend,
            plugin,
            task,
            episodes,
            seed,
            max_steps,
            record,
            policy,
            latent,
            intents,
            dev_zero_intent,
            decoder_iterations,
            fake,
            serial,
            body,
            calibration,
            cloud,
            press,
            allow_unsigned,
        } => {
            let press = press.settings(press_readable_by_plugin(&plugin, allow_unsigned))?;
            use kite_core::runtime::run::{BackendKind, IntentSpec, RunArgs};
            let intents = match (policy, intents, dev_zero_intent) {
                (Some(p), _, _) => IntentSpec::Policy {
                    policy: p,
                    latent: latent.ok_or_else(|| anyhow::anyhow!("--policy needs --latent (the latent checkpoint it was trained on)"))?,
                },
                (None, Some(l), _) => IntentSpec::Intents(l),
                (None, None, true) => IntentSpec::DevZero,
                (None, None, false) => bail!("kite run needs an intent source: --policy CHECKPOINT or --intents LABELS"),
            };
            let backend = match backend {
                RunBackend::Mujoco => BackendKind::Mujoco,
                RunBackend::Wuji => BackendKind::Wuji,
            };
            let args = RunArgs {
                backend,
                plugin,
                task,
                episodes,
                seed,
                max_steps,
                record: record.clone(),
                intents,
                fake,
                serial,
                body: Some(body),
                calibration,
                cloud,
                decoder_iterations,
                press,
                trust: trust_policy(allow_unsigned)?,
            };
            let report = kite_core::runtime::run::run_command(&args, &mut |e| {
                let ok = match e.success {
                    Some(true) => "success",
                    Some(false) => "failure",
                    None => "outcome unknown",
                };
                println!("episode {} (seed {}): {} steps, stopped by {}, {} holds, {ok}", e.episode, e.seed, e.steps, e.stopped.name(), e.holds);
            })?;
            let (known, ok) = report.successes();
            if known > 0 {
                println!("{ok}/{known} episodes successful ({:.1}%) in {:.1} s", 100.0 * ok as f64 / known as f64, report.wall_s);
            } else {
                println!("{} episodes in {:.1} s (no success detector on this backend)", report.episodes.len(), report.wall_s);
            }
            if let Some(w) = report.wuji {
                println!(
                    "wuji: {} steps, {} missed deadlines (max {:.1} ms late), {} commands applied (at most {} earlier ones unacknowledged), {} held by the safety layer; base commanded up to {:.3} m / {:.3} rad from the mount (not driven)",
                    w.steps,
                    w.missed_deadlines,
                    1e3 * w.max_late_s,
                    w.applied,
                    w.max_unacknowledged,
                    w.held,
                    w.max_base_deviation_m,
                    w.max_base_deviation_rad
                );
            }
            if let Some(r) = record {
                println!("recorded -> {}", r.display());
            }
            Ok(())
        }
        Cmd::Onboard { yaml, recipe, out, latent_root, json } => cli_onboard(&yaml, recipe, out, latent_root, json),
        Cmd::Plugin { which: PluginCmd::Info { file, body, json, allow_unsigned } } => cli_plugin_info(&file, body, json, allow_unsigned),
        Cmd::Plugin { which: PluginCmd::Trust { which } } => cli_trust(which),
        Cmd::Plugin { which: PluginCmd::Decode { file, body, examples, seed, allow_unsigned } } => {
            let plugin = kite_core::plugin::loader::Plugin::load(&file, &trust_policy(allow_unsigned)?)?;
            let b = Embodiment::load(&body)?;
            plugin.expect_body(&b)?;
            let out = decode_pairs(&b, examples, seed, |c| Ok(plugin.encode(c)?), |z, q| Ok(plugin.decode(z, q)?))?;
            println!("{}", serde_json::to_string_pretty(&out)?);
            Ok(())
        }
        Cmd::Decode { latent, body, examples, seed } => {
            let d = kite_core::plugin::runtime::RuntimeDecoder::from_checkpoint(&latent, &body)?;
            let b = Embodiment::load(&body)?;
            let out = decode_pairs(&b, examples, seed, |c| Ok(d.encode(c)?), |z, q| Ok(d.decode(z, q)?))?;
            println!("{}", serde_json::to_string_pretty(&out)?);
            Ok(())
        }
        Cmd::Bench { which: BenchCmd::Plugin { file, body, calls, python, reference_script, json } } => {
            let r = bench::plugin(&file, &body, calls, python.as_deref().map(|p| (p, reference_script.as_path())))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                println!("plugin decode latency, {} ({} DOF), one core, {} calls (best of 3 rounds):", r.body, r.dof, r.calls);
                println!("  through the plugin (C ABI): {:>8.1} us per call (target: under 500 us)", r.plugin_us);
                println!(
                    "  the same plugin unsigned:   {:>8.1} us per call (ratio signed / unsigned {:.2})",
                    r.unsigned_plugin_us,
                    r.plugin_us / r.unsigned_plugin_us,
                );
                println!(
                    "  load time, reading and checking the file: signed {:.1} ms, unsigned {:.1} ms; the checks alone in memory: checksum + signature {:.2} ms, checksum {:.2} ms",
                    r.signed_verify_ms, r.unsigned_verify_ms, r.signed_check_ms, r.unsigned_check_ms
                );
                println!("  in-process decoder:         {:>8.1} us per call", r.in_process_us);
                println!("  ratio plugin / in-process:  {:>8.2}", r.plugin_us / r.in_process_us);
                println!(
                    "  reference, burn's forward:  {:>8.1} us per call (ratio in-process / burn {:.2}; largest |dq| {:.1e})",
                    r.burn_us,
                    r.in_process_us / r.burn_us,
                    r.max_abs_diff
                );
                println!("  the network alone (inputs computed beforehand):");
                println!("    single-example decoder:   {:>8.1} us per call", r.network_us);
                match &r.torch {
                    Some(t) => println!(
                        "    PyTorch {} on one thread: {:>8.1} us per call (ratio KITE / PyTorch {:.2}; largest |residual difference| from burn {:.1e})",
                        t.version,
                        t.us_per_call,
                        r.network_us / t.us_per_call,
                        t.max_abs_diff
                    ),
                    None => println!("    (no PyTorch reference: pass --python .venv-torch/bin/python after scripts/python-env.sh torch)"),
                }
            }
            Ok(())
        }
        Cmd::Bench { which: BenchCmd::Synth { body, n, seed, repeats, out, python, reference_script, json } } => {
            let r = bench::synth(&bench::SynthBenchOptions { body, n, seed, repeats, out, python, reference_script })?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
                return Ok(());
            }
            println!("synthesis benchmark: {} pairs of {} ({} DOF), {} threads", r.n, r.body, r.dof, r.threads);
            let runs = |v: &[f64]| v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(", ");
            let (lo, hi) = r.kite_generate_runs_s.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
            println!(
                "  KITE, generate in memory      {:>8.3} s  ({:.0} pairs/s; median of {} runs, {lo:.3}-{hi:.3} s)",
                r.kite_generate_s,
                r.n as f64 / r.kite_generate_s,
                r.kite_generate_runs_s.len()
            );
            println!(
                "  KITE, generate + write shards {:>8.3} s  ({:.0} pairs/s, {:.0} MB)",
                r.kite_write_s,
                r.n as f64 / r.kite_write_s,
                r.bytes_written as f64 / 1e6
            );
            match (&r.numpy, r.ratio_generate, r.ratio_write) {
                (Some(p), Some(g), w) => {
                    let v = |k: &str| p.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
                    println!(
                        "  NumPy {} reference, same sampler in memory: {:.3} s ({:.0} pairs/s; median of {} runs: {} s)",
                        p.get("numpy").and_then(|v| v.as_str()).unwrap_or("?"),
                        v("seconds"),
                        v("pairs_per_s"),
                        r.numpy_runs_s.len(),
                        runs(&r.numpy_runs_s)
                    );
                    println!("  ratio KITE / NumPy (in memory): {g:.1}x (target: at least 20x)");
                    if let (Some(p32), Some(g32)) = (&r.numpy_f32, r.ratio_generate_f32) {
                        let v = |k: &str| p32.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
                        println!(
                            "  NumPy reference with float32 arithmetic (KITE computes in f32): {:.3} s (median of {} runs: {} s); ratio {g32:.1}x",
                            v("seconds"),
                            r.numpy_f32_runs_s.len(),
                            runs(&r.numpy_f32_runs_s)
                        );
                    }
                    if let Some(w) = w {
                        println!("  ratio KITE / NumPy (both writing to disk): {w:.1}x");
                    }
                }
                _ => println!("  (no reference: pass --python .venv/bin/python after scripts/python-env.sh)"),
            }
            Ok(())
        }
        Cmd::Bench { which: BenchCmd::Latent { recipe, steps, python, reference_script, json } } => {
            use kite_core::latent::recipe::Recipe;
            let (r, dir) = Recipe::load_or_default(recipe.as_deref())?;
            let fam: Vec<PathBuf> = r.family.iter().map(|f| dir.join(f)).collect();
            let rep = bench::latent(&r, &fam, steps.max(1), python.as_deref().map(|p| (p, reference_script.as_path())))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rep)?);
            } else {
                println!(
                    "latent benchmark, recipe {} ({} bodies, batch {} per body, {} threads)",
                    rep.recipe,
                    rep.bodies.len(),
                    rep.batch_per_body,
                    rayon::current_num_threads()
                );
                println!("  training: {:.2} steps/s ({:.0} pairs/s, data synthesis included)", rep.train_steps_per_s, rep.train_pairs_per_s);
                println!(
                    "  decoder latency, one (z, q) on one thread, {}: {:.0} us (target: under 500 us), of which {:.0} us FK, body tokens and Jacobian",
                    rep.decode_one_body, rep.decode_one_us, rep.decode_inputs_us
                );
                println!(
                    "  reference, burn's forward for a batch of one: {:.0} us; ratio runtime / burn {:.2}; largest difference {:.1e} (residual coordinates)",
                    rep.decode_burn_us,
                    rep.decode_one_us / rep.decode_burn_us,
                    rep.kernel_max_abs_diff
                );
                match &rep.torch {
                    Some(t) => {
                        println!("  training on fixed batches (no synthesis), same weights, {} threads:", rayon::current_num_threads());
                        println!("    KITE (burn):        {:>6.2} steps/s (loss before the first step {:.6})", t.kite_steps_per_s, t.kite_initial_loss);
                        println!(
                            "    PyTorch {}: {:>6.2} steps/s (loss before the first step {:.6}); ratio KITE / PyTorch {:.2}",
                            t.version,
                            t.torch_steps_per_s,
                            t.torch_initial_loss,
                            t.kite_steps_per_s / t.torch_steps_per_s
                        );
                    }
                    None => println!("  (no PyTorch reference: pass --python .venv-torch/bin/python after scripts/python-env.sh torch)"),
                }
            }
            Ok(())
        }
        Cmd::Bench { which: BenchCmd::Policy { recipe, target_dim, steps, decisions, json } } => {
            if target_dim == 0 || decisions == 0 {
                bail!("--target-dim and --decisions must be at least 1");
            }
            let r = kite_core::policy::PolicyRecipe::load_or_default(recipe.as_deref())?;
            let rep = bench::policy(&r, target_dim, steps, decisions)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&rep)?);
                return Ok(());
            }
            println!(
                "policy benchmark, recipe {} ({} parameters; {} points, target_dim {}, batch {}, horizon {}, {} actions per chunk, {} DDIM steps)",
                rep.recipe, rep.parameters, rep.num_points, rep.target_dim, rep.batch_size, rep.horizon, rep.n_action_steps, rep.num_inference_steps
            );
            for run in [&rep.one_core, &rep.all_cores] {
                println!("  {} thread(s): training {:.2} steps/s", run.threads, run.train_steps_per_s);
                for (what, s) in [("resampling step", &run.resample), ("queue-pop step", &run.queue_pop)] {
                    println!("    {what:<16} {:>5} calls: mean {:8.3} ms, p50 {:8.3} ms, p99 {:8.3} ms", s.count, s.mean_ms, s.p50_ms, s.p99_ms);
                }
            }
            Ok(())
        }
        Cmd::Bench { which: BenchCmd::Fk { body, n, repeats, python, reference_script, json } } => {
            if n == 0 || repeats == 0 {
                bail!("--n and --repeats must be at least 1");
            }
            let r = bench::fk(&bench::FkBenchOptions { body, n, repeats, python, reference_script })?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
                return Ok(());
            }
            println!("FK benchmark: {} ({} links, {} DOF), {} configurations per batch, best of {repeats}", r.body, r.links, r.dof, r.n);
            println!("  KITE f64, 1 thread      {:>12.0} configs/s  ({:.3} us/config)", r.f64_one_thread_per_s, 1e6 / r.f64_one_thread_per_s);
            println!("  KITE f32, 1 thread      {:>12.0} configs/s", r.f32_one_thread_per_s);
            println!("  KITE f64, {} threads     {:>12.0} configs/s", r.threads, r.f64_all_threads_per_s);
            println!("  KITE f32, {} threads     {:>12.0} configs/s", r.threads, r.f32_all_threads_per_s);
            match (&r.pinocchio, r.ratio_vs_pinocchio_one_thread) {
                (Some(p), Some(ratio)) => {
                    let v = |k: &str| p.get(k).and_then(|v| v.as_f64()).unwrap_or(f64::NAN);
                    println!(
                        "  pinocchio {} (Python loop, FK + frame placements) {:>12.0} configs/s; FK alone {:.0}/s",
                        p.get("pinocchio_version").and_then(|v| v.as_str()).unwrap_or("?"),
                        v("fk_plus_frames_per_s"),
                        v("fk_only_per_s")
                    );
                    println!("  ratio KITE f64 1 thread / pinocchio: {ratio:.2}x (target: at least 1/1.5 = 0.67x)");
                }
                _ => println!("  (no reference: pass --python .venv/bin/python after scripts/python-env.sh)"),
            }
            Ok(())
        }
    }
}

fn inspect(yaml: &PathBuf, json: bool) -> Result<()> {
    let body = Embodiment::load(yaml)?;
    let s = body.summary();
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    println!("{}  ({:?} body, {:?} base, {} DOF)", s.name, s.kind, s.base, s.dof);
    println!("  file          {}", s.file);
    println!("  content hash  {}", &s.content_hash[..16]);
    println!("\nconfiguration layout:");
    for slot in &s.layout {
        let lim = match (slot.lower, slot.upper) {
            (Some(l), Some(u)) => format!("[{l:+.4}, {u:+.4}]"),
            _ => "unbounded".into(),
        };
        println!("  q[{:>2}]  {:<28} {lim}", slot.index, slot.name);
    }
    println!("\njoints ({}):", s.joints.len());
    for j in &s.joints {
        let lim = if j.lower.is_empty() {
            String::new()
        } else {
            let f: Vec<String> = j.lower.iter().zip(&j.upper).map(|(l, u)| format!("[{l:+.3}, {u:+.3}]")).collect();
            f.join(" ")
        };
        println!("  {:<28} {:<10} {:<24} -> {:<24} {:<36} {lim}", j.name, j.kind, j.parent, j.child, j.drive);
    }
    println!("\nlinks ({}):", s.links.len());
    for l in &s.links {
        let kinds = if l.geometry_kinds.is_empty() { "-".to_string() } else { l.geometry_kinds.join(",") };
        println!("  {:<28} parent {:<24} geometry {:<20} {}", l.name, l.parent.as_deref().unwrap_or("(root)"), kinds, if l.contact { "contact" } else { "" });
    }
    let counts: Vec<String> = s.geometry_counts.iter().map(|(k, v)| format!("{v} {k}")).collect();
    println!("\ngeometry: {}", if counts.is_empty() { "none".into() } else { counts.join(", ") });
    if let Some(n) = s.skin_vertices {
        println!("skin: {n} MANO vertices (linear blend skinning)");
    }
    println!("contact-capable links: {}", s.contact_links.len());
    if !s.warnings.is_empty() {
        println!("\n{} warning(s) while loading (shown above on stderr)", s.warnings.len());
    }
    Ok(())
}

fn parse_list(text: &str, what: &str) -> Result<Vec<f64>> {
    text.split(',')
        .map(|v| {
            let x: f64 = v.trim().parse().with_context(|| format!("{what}: `{v}` is not a number"))?;
            if !x.is_finite() {
                bail!("{what}: `{v}` is not a finite number");
            }
            Ok(x)
        })
        .collect()
}

fn fk(yaml: &PathBuf, q: Option<String>, joints: &[String], base: Option<String>, only: &[String], json: bool) -> Result<()> {
    let body = Embodiment::load(yaml)?;
    let model = &body.model;
    let config = match q {
        Some(text) => {
            let v = parse_list(&text, "--q")?;
            if v.len() != model.dof() {
                bail!("--q has {} values; {} has {} DOF (see `kite inspect {}`)", v.len(), model.name, model.dof(), yaml.display());
            }
            if model.layout.base == BaseKind::Floating {
                let a1 = nalgebra::Vector3::new(v[3], v[4], v[5]);
                let a2 = nalgebra::Vector3::new(v[6], v[7], v[8]);
                if a1.norm() < 1e-9 || a1.cross(&a2).norm() < 1e-9 * a1.norm() * a2.norm().max(1e-300) {
                    bail!("--q: the base rotation q[3..9] is degenerate; expected two non-parallel, non-zero column vectors (identity: 1,0,0,0,1,0)");
                }
            }
            v
        }
        None => {
            let mut v = model.neutral_configuration();
            for kv in joints {
                let (name, val) = kv.split_once('=').with_context(|| format!("--joint {kv}: expected NAME=VALUE"))?;
                let val = parse_list(val, &format!("--joint {name}"))?;
                let i = model.layout.slot_index(name).with_context(|| {
                    use kite_core::embodiment::JointDrive;
                    let names: Vec<&str> = model.layout.slots[model.layout.joint_offset()..].iter().map(|s| s.name.as_str()).collect();
                    let why = match model.joints.iter().find(|j| j.name == name).map(|j| &j.drive) {
                        Some(JointDrive::Mimic { leader, multiplier, offset, .. }) => format!(
                            "`{name}` is a mimic joint: it follows `{}` ({multiplier} x {} + {offset}); set that joint instead",
                            model.joints[*leader].name, model.joints[*leader].name
                        ),
                        Some(JointDrive::Locked { value }) => format!("`{name}` is locked at {value} by the body YAML"),
                        Some(JointDrive::None) => format!("`{name}` is a fixed joint"),
                        _ => format!("{} has no configuration slot `{name}`", model.name),
                    };
                    format!("--joint: {why}; expected one of: {}", names.join(", "))
                })?;
                let s = &model.layout.slots[i];
                if val[0] < s.lower || val[0] > s.upper {
                    bail!("--joint {name}={}: outside the limits [{}, {}]", val[0], s.lower, s.upper);
                }
                v[i] = val[0];
            }
            if let Some(b) = base {
                if model.layout.base != BaseKind::Floating {
                    bail!("--base: {} has a fixed base", model.name);
                }
                let b = parse_list(&b, "--base")?;
                if b.len() != 6 {
                    bail!("--base: expected x,y,z,roll,pitch,yaw (6 values), got {}", b.len());
                }
                v[..3].copy_from_slice(&b[..3]);
                let r = Rotation3::from_euler_angles(b[3], b[4], b[5]);
                v[3..FLOATING_BASE_DOF].copy_from_slice(&rotation_to_6d(r.matrix()));
            }
            v
        }
    };
    let poses = model.fk_plan::<f64>().poses(&config);
    for name in only {
        if model.link_index(name).is_none() {
            bail!("--link: {} has no link `{name}`", model.name);
        }
    }
    #[derive(serde::Serialize)]
    struct LinkPose<'a> {
        link: &'a str,
        position_m: [f64; 3],
        quaternion_wxyz: [f64; 4],
        rpy_rad: [f64; 3],
    }
    let rows: Vec<LinkPose> = model
        .links
        .iter()
        .zip(&poses)
        .filter(|(l, _)| only.is_empty() || only.contains(&l.name))
        .map(|(l, p)| {
            let q = UnitQuaternion::from_rotation_matrix(&p.rotation);
            let (r, pi, y) = p.rotation.euler_angles();
            LinkPose {
                link: &l.name,
                position_m: [p.translation.x, p.translation.y, p.translation.z],
                quaternion_wxyz: [q.w, q.i, q.j, q.k],
                rpy_rad: [r, pi, y],
            }
        })
        .collect();
    if json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "body": model.name, "q": config, "links": rows }))?);
        return Ok(());
    }
    println!("{}: world pose of {} link(s)  (position m, rpy rad)", model.name, rows.len());
    for r in &rows {
        let (p, e) = (r.position_m, r.rpy_rad);
        println!("  {:<28} xyz [{:+.5} {:+.5} {:+.5}]  rpy [{:+.4} {:+.4} {:+.4}]", r.link, p[0], p[1], p[2], e[0], e[1], e[2]);
    }
    Ok(())
}

fn cli_label(
    demos: &std::path::Path,
    latent: &std::path::Path,
    task: Option<&std::path::Path>,
    out: Option<PathBuf>,
    source: kite_core::contact::labels::ContactSource,
    rule: kite_core::contact::SlotRule,
) -> Result<()> {
    use kite_core::contact::labels::{default_labels_path, label_demos_with};
    let start = std::time::Instant::now();
    let pb = progress_bar(0, "episodes");
    let labels = label_demos_with(demos, latent, task, None, source, rule, &mut |done, total| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    })?;
    pb.finish_and_clear();
    let out = out.unwrap_or_else(|| default_labels_path(demos));
    labels.save(&out)?;
    let m = &labels.meta;
    let frames: usize = m.episodes.iter().map(|e| e.frames).sum();
    let mut per_k = [0usize; kite_core::contact::K_TRAJ_MAX + 1];
    for e in &m.episodes {
        per_k[e.indices.len()] += 1;
    }
    let fallback = m.episodes.iter().filter(|e| e.fallback).count();
    let mean_comp = m.episodes.iter().map(|e| e.mean_components).sum::<f64>() / m.episodes.len().max(1) as f64;
    println!(
        "{}: {} of {} ({}), {} episodes labelled, {} discarded (no contact), {frames} frames, dim Z {}",
        demos.display(),
        m.task,
        m.source,
        kite_core::plugin::runtime::short(&m.source_hash),
        m.episodes.len(),
        m.discarded.len(),
        m.z_dim
    );
    let ks: Vec<String> = (2..=kite_core::contact::K_TRAJ_MAX).filter(|&k| per_k[k] > 0).map(|k| format!("K={k}: {}", per_k[k])).collect();
    println!("  contact slots per trajectory: {}; mean components per contact frame {mean_comp:.2}; two-from-one-cluster fallback {fallback}", ks.join(", "));
    println!(
        "  latent {} ({}) -> {} in {:.1} s",
        latent.display(),
        kite_core::plugin::runtime::short(&m.latent_id),
        out.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The cell of an Oracle study (`flag`): --task/--source/--target, or all three
/// left out for `default` (task, source, target); refused in another mode.
fn oracle_study_cell(
    flag: &str,
    mode: &str,
    task: Option<String>,
    source: Option<String>,
    target: Option<String>,
    default: [&str; 3],
) -> Result<(String, String, String)> {
    if mode != "oracle" {
        bail!("{flag} replays Oracle intents; use --mode oracle (got `{mode}`)");
    }
    match (task, source, target) {
        (Some(t), Some(s), Some(g)) => Ok((t, s, g)),
        (None, None, None) => Ok((default[0].to_string(), default[1].to_string(), default[2].to_string())),
        _ => bail!("{flag} takes one cell (--task T --source S --target E) or none ({} {} -> {})", default[0], default[1], default[2]),
    }
}

#[allow(clippy::too_many_arguments)]
/// The press after the decoder (`kite eval`, `kite run`; kite_core::runtime::press).
#[derive(clap::Args, Debug, Clone, Copy)]
struct PressArgs {
    /// Press after the decoder: an active requested contact (within --press-activity-mm of
    /// the observed object cloud) is pressed this far past the surface along its normal,
    /// through the joints alone (see --press-base), millimetres; 0 turns it off. Default
    /// 5, the DexGraspNet-style depth, where the latent space's anchors are its contacts
    /// (`model.anchors: sorted_contacts`, the default recipe's), else 0: on the default
    /// checkpoint it raised or held every cube and keyboard cell (docs/results/ladder.md).
    #[arg(long)]
    press_mm: Option<f64>,
    /// The press's activity radius around the observed object cloud, millimetres.
    #[arg(long, default_value_t = 1000.0 * kite_core::runtime::press::DEFAULT_PRESS_ACTIVITY_M)]
    press_activity_mm: f64,
    /// Before the press, land every requested contact within this distance of a body
    /// point facing it on that point (positions and normals), millimetres (0: off).
    #[arg(long, default_value_t = 0.0)]
    land_mm: f64,
    /// With --land-mm: each requested contact keeps the body point it was first landed
    /// with for the whole episode: a body point facing it (normal within 30 degrees),
    /// where the measured body already realizes it, else on the decoded command.
    /// `--land-mm 20 --stick` lifts every cube on the Robotiq self cell (17% alone)
    /// and lowers the cross-body cube cells (docs/results/ladder.md).
    #[arg(long, requires = "land_mm")]
    stick: bool,
    /// With --stick: a requested contact is matched and stuck only once it lies within
    /// --press-activity-mm of the observed object cloud; until then the decoder alone
    /// places it.
    #[arg(long, requires = "stick")]
    stick_on_contact: bool,
    /// Press with the floating base free as well as the joints (the earlier press; it
    /// lowered the cube cells). By default the base is held where the decoder, or the
    /// landing, put it.
    #[arg(long)]
    press_base: bool,
}

/// Whether the latent checkpoint `latent`'s anchors are its contacts, which the
/// press reads (None when it cannot be read: the command reports that itself).
fn press_readable_by_checkpoint(latent: &Path) -> Option<bool> {
    kite_core::latent::train::Checkpoint::read_info(latent).ok().map(|i| kite_core::runtime::press::ContactPress::reads_anchors(&i.model))
}

/// [`press_readable_by_checkpoint`] for a decoder plugin's latent space.
fn press_readable_by_plugin(plugin: &Path, allow_unsigned: bool) -> Option<bool> {
    kite_core::plugin::loader::Plugin::load(plugin, &trust_policy(allow_unsigned).ok()?)
        .ok()
        .map(|p| kite_core::runtime::press::ContactPress::reads_anchors(&p.meta().model))
}

impl PressArgs {
    /// The press settings; without --press-mm the default depth where the latent space's
    /// anchors can be read as contacts (`readable`: Some(false) when they cannot), else none.
    fn settings(&self, readable: Option<bool>) -> Result<kite_core::runtime::press::PressSettings> {
        let depth_m = match self.press_mm {
            Some(mm) => mm / 1000.0,
            None if readable == Some(false) => {
                eprintln!("kite: the press after the decoder is off: this latent space's psi blends the contacts into its anchors (model.anchors: pointer)");
                0.0
            }
            None => kite_core::runtime::press::DEFAULT_PRESS_DEPTH_M,
        };
        let p = kite_core::runtime::press::PressSettings {
            depth_m,
            activity_m: self.press_activity_mm / 1000.0,
            land_m: self.land_mm / 1000.0,
            stick: self.stick,
            stick_on_contact: self.stick_on_contact,
            joints_only: !self.press_base,
            ..Default::default()
        };
        p.check().map_err(|e| anyhow::anyhow!("--press-mm / --press-activity-mm / --land-mm / --stick: {e}"))?;
        Ok(p)
    }
}

/// `kite eval --ladder`: every rung of one cell, then the ladder table.
#[allow(clippy::too_many_arguments)]
fn cli_eval_ladder(
    task: &str,
    source: &str,
    target: &str,
    episodes: usize,
    latent: &std::path::Path,
    tasks: &std::path::Path,
    out: &std::path::Path,
    record: bool,
    reuse: bool,
    decoder_iterations: usize,
    press: kite_core::runtime::press::PressSettings,
    slot_rule: kite_core::contact::SlotRule,
    policy_root: &std::path::Path,
) -> Result<Vec<kite_core::eval::CellResult>> {
    use kite_core::eval::{ladder, table::Cell};
    let stem = format!("{task}_{source}_{target}");
    let pb = progress_bar(episodes as u64, "episodes");
    let mut rows = Vec::new();
    for mode in ladder::LADDER_MODES {
        if ladder::Rung::from_mode(mode).is_some() && source != target {
            continue;
        }
        if mode == "full" && !policy_root.join(task).join("latent").join(kite_core::policy::retarget::RETARGET_FILE).exists() {
            pb.suspend(|| println!("{mode}: skipped, no policy in {}", policy_root.join(task).join("latent").display()));
            continue;
        }
        // The replays are the source's own commands and measurements: no press on top.
        let press = if matches!(ladder::Rung::from_mode(mode), Some(ladder::Rung::ReplayCommanded | ladder::Rung::ReplayMeasured)) {
            kite_core::runtime::press::PressSettings::off()
        } else {
            press
        };
        let plan = kite_core::eval::EvalPlan {
            mode,
            cells: vec![Cell::new(task, source, target)],
            episodes,
            latent,
            tasks_dir: tasks,
            out_dir: out,
            record,
            table_stem: &stem,
            decoder_iterations,
            press,
            slot_rule,
            policy_root,
            reuse,
        };
        let mut r = kite_core::eval::run_plan(&plan, &mut |_, _, what, done, total, ok| {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
            pb.set_message(format!("{mode}: {what}: {ok} ok"));
        })?;
        let r = r.remove(0);
        pb.suspend(|| println!("{mode}: {:.0}% ({}/{})", r.success_pct(), r.successes(), r.episodes.len()));
        rows.push(r);
    }
    pb.finish_and_clear();
    let dir = out.join("ladder");
    kite_core::eval::table::write_ladder(&dir, &stem, &rows)?;
    print!("{}", kite_core::eval::table::ladder_markdown(&rows));
    println!("-> {}/{stem}.md, .csv, .png", dir.display());
    Ok(rows)
}

#[allow(clippy::too_many_arguments)]
fn cli_eval_transfer(
    mode: &str,
    task: Option<String>,
    source: Option<String>,
    target: Option<String>,
    table: bool,
    self_cells: bool,
    episodes: usize,
    latent: &std::path::Path,
    tasks: &std::path::Path,
    out: &std::path::Path,
    record: bool,
    reuse: bool,
    decoder_iterations: usize,
    press: kite_core::runtime::press::PressSettings,
    slot_rule: kite_core::contact::SlotRule,
    policy_root: &std::path::Path,
) -> Result<()> {
    use kite_core::eval::table::{cells as cell_list, Cell, SELF_CELLS, TABLE1};
    let mut cells: Vec<Cell> = match (task, source, target) {
        (Some(t), Some(s), Some(g)) => vec![Cell::new(&t, &s, &g)],
        _ if table => cell_list(&TABLE1),
        _ if self_cells => Vec::new(),
        _ => anyhow::bail!("name one cell (--task T --source S --target E) or pass --table (or --self)"),
    };
    if self_cells {
        cells.extend(cell_list(&SELF_CELLS));
    }
    let stem = if cells.len() == 1 { format!("{}_{}_{}", cells[0].task, cells[0].source, cells[0].target) } else { "table".to_string() };
    let plan = kite_core::eval::EvalPlan {
        mode,
        cells,
        episodes,
        latent,
        tasks_dir: tasks,
        out_dir: out,
        record,
        table_stem: &stem,
        decoder_iterations,
        press,
        slot_rule,
        policy_root,
        reuse,
    };
    let pb = progress_bar(episodes as u64, "episodes");
    let start = std::time::Instant::now();
    let results = kite_core::eval::run_plan(&plan, &mut |i, n, what, done, total, ok| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
        pb.set_message(format!("[{}/{n}] {what}: {ok} ok", i + 1));
    })?;
    pb.finish_and_clear();
    print!("{}", kite_core::eval::table::markdown(mode, &results));
    let dir = out.join(mode);
    println!(
        "{} cells, {} episodes in {:.1} s -> {}/{stem}.md, .csv, .png",
        results.len(),
        results.iter().map(|r| r.episodes.len()).sum::<usize>(),
        start.elapsed().as_secs_f64(),
        dir.display()
    );
    Ok(())
}

fn cli_retarget(
    task: &std::path::Path,
    demos: &std::path::Path,
    latent: &std::path::Path,
    recipe: Option<&std::path::Path>,
    target: &str,
    out: Option<PathBuf>,
    resume: bool,
) -> Result<()> {
    use kite_core::policy::retarget::{retarget_policy, RetargetOptions};
    let recipe = kite_core::policy::PolicyRecipe::load_or_default(recipe)?;
    let name = kite_core::sim::Task::load(task)?.name().to_string();
    let out = out.unwrap_or_else(|| PathBuf::from("out/policy").join(&name).join(target));
    let pb = progress_bar(0, "labelling");
    let opts = RetargetOptions { task_path: task, demos, latent, recipe: &recipe, out_dir: &out, target_kind: target, resume };
    let (report, info) = retarget_policy(&opts, &mut |stage, done, total, loss| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
        pb.set_message(if loss.is_finite() { format!("{stage} (loss {loss:.4})") } else { stage.to_string() });
    })?;
    pb.finish_and_clear();
    println!(
        "{name}: pi ({target}) trained on {} demonstrations of {} ({} frames, {} discarded without contact), latent {} ({})",
        info.episodes,
        info.source,
        info.frames,
        info.discarded,
        latent.display(),
        kite_core::plugin::runtime::short(&info.latent_id)
    );
    let resumed = report.resumed_from.map(|s| format!(", resumed at step {s}")).unwrap_or_default();
    if report.steps_run == 0 {
        println!("  the training in {} had finished all {} steps; nothing left to run", out.display(), report.total_steps);
        return Ok(());
    }
    println!(
        "  {} steps ({} run) in {:.1} s ({:.2} steps/s{resumed}), final loss {:.4} -> {}",
        report.total_steps,
        report.steps_run,
        report.seconds,
        report.steps_per_s,
        report.final_loss,
        out.display()
    );
    Ok(())
}

fn progress_bar(total: u64, what: &str) -> Progress {
    Progress::new(total, what)
}

fn cli_template(yaml: &PathBuf, out: Option<PathBuf>, points: Option<usize>, seed: Option<u64>, no_cache: bool, json: bool) -> Result<()> {
    use kite_core::geometry::{default_cache_dir, BodyTokens, SurfaceGraph, Template};
    let mut body = Embodiment::load(yaml)?;
    if let Some(p) = points {
        body.spec.template.points = p;
    }
    if let Some(s) = seed {
        body.spec.template.seed = s;
    }
    let t0 = std::time::Instant::now();
    let (template, cached) = if no_cache {
        (Template::build(&body, body.spec.template.points, body.spec.template.seed)?, false)
    } else {
        Template::load_or_build(&body, &default_cache_dir())?
    };
    let graph = SurfaceGraph::build(&template, &body.model);
    let tokens = BodyTokens::choose(&template, body.spec.tokens.count);
    let stats = template.stats(&body.model);
    let dir = out.unwrap_or_else(|| PathBuf::from("out").join(&body.model.name).join("template"));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    template.save(&dir.join("template.safetensors"))?;
    let pictures = kite_core::geometry::pictures::template_pictures(&body, &template, &tokens, &dir)?;
    let comps = graph.components(&(0..template.len()).collect::<Vec<_>>()).len();
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "body": body.model.name, "cached": cached, "stats": stats,
                "graph": { "edges": graph.edge_count(), "radius_m": graph.radius_m, "components": comps },
                "tokens": tokens.indices, "files": pictures.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
            }))?
        );
        return Ok(());
    }
    println!("{}: {} template points ({}, {:.2} s)", body.model.name, stats.points, if cached { "from cache" } else { "built" }, t0.elapsed().as_secs_f64());
    println!(
        "  nearest-neighbour spacing: mean {:.2} mm, CV {:.3}, min {:.2} mm, max {:.2} mm",
        1e3 * stats.nn_mean_m,
        stats.nn_cv,
        1e3 * stats.nn_min_m,
        1e3 * stats.nn_max_m
    );
    println!("  surface graph: {} edges (radius {:.2} mm), {} connected component(s)", graph.edge_count(), 1e3 * graph.radius_m, comps);
    println!("  body tokens: {} (template indices {:?}...)", tokens.len(), &tokens.indices[..tokens.len().min(8)]);
    println!("  points per link:");
    for (l, n) in &stats.points_per_link {
        println!("    {l:<28} {n}");
    }
    for p in &pictures {
        println!("  wrote {}", p.display());
    }
    Ok(())
}

fn cli_verify_dataset(dir: &Path) -> Result<()> {
    let d = kite_core::synth::store::Dataset::open(dir)?;
    d.verify()?;
    let m = &d.manifest;
    println!("{}: {} pairs of `{}` in {} shard(s); every shard matches its SHA-256 and the manifest", dir.display(), m.n, m.body, m.shards.len());
    Ok(())
}

fn cli_synth(yaml: &Path, n: u64, seed: u64, out: &Path, shard_size: usize, preview: Option<usize>, force: bool) -> Result<()> {
    use kite_core::geometry::{default_cache_dir, Template};
    use kite_core::synth::store::{synthesize, SynthOptions};
    if let Some(k) = preview {
        kite_core::synth::preview::check_preview_count(k)?;
    }
    let body = Embodiment::load(yaml)?;
    let (template, _) = Template::load_or_build(&body, &default_cache_dir())?;
    let pb = progress_bar(n, "synthesize");
    let t0 = std::time::Instant::now();
    let manifest = synthesize(&body, &template, &SynthOptions { n, seed, shard_size, out_dir: out.to_path_buf(), force }, &|done| pb.set_position(done))?;
    pb.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "{}: {} pairs in {} shard(s) -> {} ({:.2} s, {:.0} pairs/s)",
        manifest.body,
        manifest.n,
        manifest.shards.len(),
        out.display(),
        secs,
        manifest.n as f64 / secs
    );
    if let Some(k) = preview {
        let p = kite_core::synth::preview::preview_png(&body, &template, seed, k, &out.join("preview.png"))?;
        println!("  wrote {}", p.display());
    }
    Ok(())
}

fn print_eval(evals: &[kite_core::latent::eval::BodyEval]) {
    let iterations = evals.first().map(|e| e.iterations).unwrap_or(1);
    println!(
        "\ncontact error: requested contact to the body's surface (the bar: decoder at most {:.0}% of q_init); point: to the template point the synthesis picked;",
        100.0 * kite_core::latent::eval::DECODER_RATIO_BAR
    );
    println!(
        "facing: to the nearest body point facing the contact (outward normal within {} degrees), the decoder's and q_init's",
        kite_core::geometry::FACING_NORMAL_DEG
    );
    println!("decoder: one application q = g(z, q_init), the paper's form; x{iterations}: q <- g(z, q) applied {iterations} times, what the runtime commands");
    println!(
        "{:<16} {:>8} {:>8} {:>7} {:>6} | {:>8} {:>6} | {:>8} {:>8} {:>6} | {:>7} {:>7} | {:>7} {:>8} | {:>8} {:>8} {:>7}",
        "body",
        "decoder",
        "q_init",
        "IK",
        "ratio",
        format!("x{iterations}"),
        "ratio",
        "point",
        "q_init",
        "ratio",
        "facing",
        "q_init",
        "normal",
        "unmasked",
        "dec us",
        format!("x{iterations} us"),
        "IK us"
    );
    println!(
        "{:<16} {:>8} {:>8} {:>7} {:>6} | {:>8} {:>6} | {:>8} {:>8} {:>6} | {:>7} {:>7} | {:>7} {:>8} | {:>8} {:>8} {:>7}",
        "", "mm", "mm", "mm", "", "mm", "", "mm", "mm", "", "mm", "mm", "deg", "motion", "/sample", "/sample", "/sample"
    );
    for e in evals {
        println!(
            "{:<16} {:>8.2} {:>8.2} {:>7.2} {:>6.2} | {:>8.2} {:>6.2} | {:>8.2} {:>8.2} {:>6.2} | {:>7.2} {:>7.2} | {:>7.2} {:>8.4} | {:>8.1} {:>8.1} {:>7.1}",
            e.body,
            e.decoder.contact_error_mm,
            e.q_init.contact_error_mm,
            e.ik.contact_error_mm,
            e.ratio_to_q_init,
            e.iterated.contact_error_mm,
            e.iterated_ratio_to_q_init,
            e.decoder.selected_point_error_mm,
            e.q_init.selected_point_error_mm,
            e.selected_point_ratio,
            e.decoder.facing_error_mm,
            e.q_init.facing_error_mm,
            e.decoder.normal_error_deg,
            e.decoder.unmasked_motion,
            e.decoder.us_per_sample,
            e.iterated.us_per_sample,
            e.ik.us_per_sample
        );
    }
}

struct Family {
    bodies: Vec<Embodiment>,
    templates: Vec<kite_core::geometry::Template>,
}

fn load_family(paths: &[PathBuf]) -> Result<Family> {
    let mut bodies = Vec::new();
    let mut templates = Vec::new();
    for p in paths {
        let b = Embodiment::load(p)?;
        let (t, _) = kite_core::geometry::Template::load_or_build(&b, &kite_core::geometry::default_cache_dir())?;
        bodies.push(b);
        templates.push(t);
    }
    Ok(Family { bodies, templates })
}

#[allow(clippy::too_many_arguments)]
fn cli_train(
    recipe: Option<PathBuf>,
    out: Option<PathBuf>,
    resume: bool,
    force: bool,
    extend: Option<PathBuf>,
    add: Vec<PathBuf>,
    steps: Option<u64>,
    no_eval: bool,
) -> Result<()> {
    use kite_core::latent::{data::BodyData, recipe::Recipe, train};
    let (mut r, dir) = Recipe::load_or_default(recipe.as_deref())?;
    if let Some(s) = steps {
        r.train.steps = s;
    }
    let mut paths: Vec<PathBuf> = r.family.iter().map(|f| dir.join(f)).collect();
    let start = match (&extend, resume) {
        (Some(ck), _) => {
            let info = train::Checkpoint::read_info(ck)?;
            // The checkpoint's bodies first and in order, then the new ones.
            paths = info
                .family
                .iter()
                .map(|m| {
                    paths
                        .iter()
                        .chain(add.iter())
                        .find(|p| Embodiment::load(p).map(|b| b.model.name == m.name).unwrap_or(false))
                        .cloned()
                        .ok_or_else(|| anyhow::anyhow!("the checkpoint's body `{}` is not in the recipe's family; name its YAML with --add", m.name))
                })
                .collect::<Result<_>>()?;
            for a in &add {
                let name = Embodiment::load(a)?.model.name;
                if info.family.iter().any(|m| m.name == name) {
                    bail!("--add {}: `{name}` is already in the checkpoint's family", a.display());
                }
                paths.push(a.clone());
            }
            train::Start::Extend { from: ck.clone(), replace: force }
        }
        (None, true) => train::Start::Resume,
        (None, false) if force => train::Start::Replace,
        (None, false) => train::Start::Fresh,
    };
    let fam = load_family(&paths)?;
    let data: Vec<BodyData> = fam.bodies.iter().zip(&fam.templates).map(|(b, t)| BodyData::new(b, t, &r.model, r.seed)).collect();
    let out = out.unwrap_or_else(|| PathBuf::from("out/latent").join(&r.name));
    {
        let dev = train::device(r.device)?;
        let shapes: Vec<_> = data.iter().map(|d| d.head_shape()).collect();
        let m = r.model.init(&shapes, &dev);
        let (shared, head, enc) = m.parameter_counts(0);
        println!(
            "family: {}; model: encoder {enc} parameters, shared decoder {shared}, {} projector {head} -> {:.1}% of its decoder shared",
            data.iter().map(|d| format!("{} ({} DOF)", d.body.model.name, d.dof())).collect::<Vec<_>>().join(", "),
            data[0].body.model.name,
            100.0 * shared as f64 / (shared + head) as f64
        );
    }
    let pb = progress_bar(r.train.steps, "train");
    let (model, summary) = train::train(&data, &r, &out, start, &|p| {
        pb.set_position(p.step);
        if p.step % 10 == 0 {
            let mean = p.loss.iter().sum::<f64>() / p.loss.len() as f64;
            pb.set_message(format!("loss {mean:.3}"));
        }
    })?;
    pb.finish_and_clear();
    println!(
        "trained {} steps in {:.1} s{}; final loss per body: {}",
        summary.steps,
        summary.seconds,
        summary.resumed_from.map(|s| format!(" (resumed at step {s})")).unwrap_or_default(),
        data.iter().zip(&summary.final_loss).map(|(d, l)| format!("{} {l:.4}", d.body.model.name)).collect::<Vec<_>>().join(", ")
    );
    let curves = kite_core::latent::curves::write_curves(&out, &data)?;
    println!("wrote {}", curves.display());
    println!("checkpoint: {}", train::Checkpoint::dir(&out).display());
    if !no_eval {
        let dev = train::device(r.device)?;
        let evals: Vec<_> = data
            .iter()
            .enumerate()
            .map(|(i, d)| {
                kite_core::latent::eval::evaluate(
                    &model,
                    i,
                    d,
                    r.eval.examples_per_body,
                    200.min(r.eval.examples_per_body),
                    kite_core::latent::eval::DEFAULT_DECODER_ITERATIONS,
                    &dev,
                )
            })
            .collect();
        print_eval(&evals);
        kite_core::io::write_atomic(&out.join("eval.json"), serde_json::to_string_pretty(&evals)?.as_bytes())?;
        let _ = dev;
    }
    Ok(())
}

fn cli_eval(ck: &Path, examples: Option<usize>, ik_examples: usize, iterations: usize, json: bool) -> Result<()> {
    use kite_core::latent::{data::BodyData, train};
    let info = train::Checkpoint::read_info(ck)?;
    let r = info.recipe.clone();
    let fam = load_family(&train::checkpoint_family_paths(&info, std::path::Path::new("recipes")))?;
    let data: Vec<BodyData> = fam.bodies.iter().zip(&fam.templates).map(|(b, t)| BodyData::new(b, t, &r.model, r.seed)).collect();
    let members = train::family_members(&data);
    train::check_family(ck, &info, &members, false)?;
    let dev = train::device(r.device)?;
    let shapes: Vec<_> = data.iter().map(|d| d.head_shape()).collect();
    let model = train::Checkpoint::load_model(ck, r.model.init(&shapes, &dev), false)?;
    let n = examples.unwrap_or(r.eval.examples_per_body);
    let evals: Vec<_> = data.iter().enumerate().map(|(i, d)| kite_core::latent::eval::evaluate(&model, i, d, n, ik_examples, iterations, &dev)).collect();
    if json {
        println!("{}", serde_json::to_string_pretty(&evals)?);
    } else {
        println!("checkpoint {} (step {}), {n} held-out pairs per body", ck.display(), info.step);
        print_eval(&evals);
    }
    Ok(())
}

#[derive(serde::Serialize)]
struct DecodedPair {
    q_init: Vec<f64>,
    z: Vec<f32>,
    q: Vec<f64>,
}

/// Held-out-style pairs of `body` (seed `seed`), encoded and decoded by the given functions.
fn decode_pairs(
    body: &Embodiment,
    n: usize,
    seed: u64,
    encode: impl Fn(&[[f64; 6]]) -> Result<Vec<f32>>,
    decode: impl Fn(&[f32], &[f64]) -> Result<Vec<f64>>,
) -> Result<Vec<DecodedPair>> {
    let (template, _) = kite_core::geometry::Template::load_or_build(body, &kite_core::geometry::default_cache_dir())?;
    let sampler = kite_core::synth::Sampler::new(&body.model, &template);
    let mut sc = kite_core::synth::Scratch::default();
    (0..n as u64)
        .map(|i| {
            let e = sampler.example(seed, i, &mut sc);
            let z = encode(&e.contacts[..e.k])?;
            let q = decode(&z, &e.q_init)?;
            Ok(DecodedPair { q_init: e.q_init, z, q })
        })
        .collect()
}

/// The trust store of the configuration directory, with `--allow-unsigned`.
fn trust_policy(allow_unsigned: bool) -> Result<kite_core::plugin::trust::TrustPolicy> {
    Ok(kite_core::plugin::trust::TrustPolicy { allow_unsigned, ..kite_core::plugin::trust::TrustPolicy::from_config()? })
}

fn cli_trust(which: TrustCmd) -> Result<()> {
    use kite_core::plugin::trust::*;
    let dir = config_dir()?;
    let mut store = TrustStore::load(&dir)?;
    match which {
        TrustCmd::Add { key_or_plugin, label } => {
            let path = Path::new(&key_or_plugin);
            let (key, default_label) = if path.is_file() {
                let bytes = kite_core::io::read_input_file(path, kite_core::plugin::loader::MAX_PLUGIN_BYTES)
                    .with_context(|| format!("{}: cannot read", path.display()))?;
                let u = kite_core::plugin::bundle::unseal_signed(path, &bytes)?;
                let key = u.signer.ok_or_else(|| anyhow::anyhow!("{}: the plugin is not signed: there is no key to trust", path.display()))?;
                let body = kite_core::plugin::bundle::Bundle::from_bytes(u.payload).map(|b| b.meta.body).unwrap_or_else(|_| "?".into());
                (key, format!("signer of {} (body {body})", path.file_name().unwrap_or_default().to_string_lossy()))
            } else {
                (parse_key(&key_or_plugin)?, "added by hand".to_string())
            };
            let label = label.unwrap_or(default_label);
            let new = store.add(key, &label);
            store.save()?;
            println!("{} key {} ({label}) in {}", if new { "trusted" } else { "relabelled" }, key_hex(&key), store.path.display());
        }
        TrustCmd::List => {
            let own = own_public_key(&dir);
            if store.keys.is_empty() {
                println!("no trusted keys in {} (`kite onboard` creates this machine's key and trusts it)", store.path.display());
            }
            for (k, label) in &store.keys {
                let mine = if own.as_ref() == Some(k) { "  [this machine's signing key]" } else { "" };
                println!("{} {label}{mine}", key_hex(k));
            }
        }
        TrustCmd::Remove { key } => {
            let key = parse_key(&key)?;
            if !store.remove(&key) {
                bail!("key {} is not in the trust store {}", key_hex(&key), store.path.display());
            }
            store.save()?;
            println!("no longer trusted: {} (in {})", key_hex(&key), store.path.display());
        }
    }
    Ok(())
}

/// This machine's public key, when its signing key exists (never created here).
fn own_public_key(dir: &Path) -> Option<ed25519_dalek::VerifyingKey> {
    dir.join(kite_core::plugin::trust::SIGNING_KEY_FILE)
        .exists()
        .then(|| kite_core::plugin::trust::signing_key(dir, "").ok().map(|(k, _)| k.verifying_key()))
        .flatten()
}

fn cli_plugin_info(file: &Path, body: Option<PathBuf>, json: bool, allow_unsigned: bool) -> Result<()> {
    use kite_core::plugin::abi::*;
    let p = kite_core::plugin::loader::Plugin::load(file, &trust_policy(allow_unsigned)?)?;
    if let Some(b) = &body {
        p.expect_body(&Embodiment::load(b)?)?;
    }
    if json {
        println!("{}", p.string(KEY_METADATA_JSON)?);
        return Ok(());
    }
    let m = p.meta();
    println!("plugin {}", file.display());
    println!("  ABI version {}, KITE {}", p.info.abi_version, p.string(KEY_KITE_VERSION)?);
    println!("  body `{}`, content hash {}", p.string(KEY_BODY_NAME)?, p.string(KEY_CONTENT_HASH)?);
    match (&p.signer, &p.signer_label) {
        (Some(k), Some(l)) => {
            println!("  signed by key {} (trusted: {l}); read and verified in {:.1} ms", kite_core::plugin::trust::key_hex(k), 1e3 * p.verify_seconds)
        }
        (Some(k), None) => println!("  signed by key {} (NOT trusted; loaded because of --allow-unsigned)", kite_core::plugin::trust::key_hex(k)),
        (None, _) => println!("  UNSIGNED (loaded because of --allow-unsigned)"),
    }
    println!("  latent space: dim(Z) = {}, recipe `{}`, family {} (step {})", p.info.z_dim, p.string(KEY_RECIPE)?, m.family.join(", "), m.latent_step);
    println!("  psi: up to {} contacts of {} values (world position m, unit normal)", p.info.max_contacts, p.info.contact_features);
    println!(
        "  configuration: {} slots{}",
        p.info.dof,
        if p.info.floating_base == 1 { " (floating base: translation m, 6D rotation, then joints)" } else { "" }
    );
    for s in 0..p.info.dof as usize {
        let (lo, hi) = p.slot_limits(s)?;
        println!("    {s:>3} {:<28} [{lo:>9.4}, {hi:>9.4}]", p.slot_name(s)?);
    }
    if let Some(b) = body {
        println!("  built for {}: yes", b.display());
    }
    Ok(())
}

fn cli_onboard(yaml: &PathBuf, recipe: Option<PathBuf>, out: Option<PathBuf>, latent_root: PathBuf, json: bool) -> Result<()> {
    use kite_core::latent::recipe::Recipe;
    use kite_core::onboard::{onboard, Event, OnboardOptions};
    let (r, dir) = Recipe::load_or_default(recipe.as_deref())?;
    let body = Embodiment::load(yaml)?;
    let out = out.unwrap_or_else(|| PathBuf::from("out/onboard").join(&body.model.name));
    let library = kite_core::plugin::emit::generic_library()?;
    let registry = Some(kite_core::registry::beside(&latent_root));
    let opts = OnboardOptions { yaml: yaml.clone(), recipe: r, recipe_dir: dir, out, latent_root, library, registry };
    let bar = std::sync::Mutex::new(None::<Progress>);
    let report = onboard(&opts, &|e| {
        let mut b = bar.lock().unwrap();
        match e {
            Event::StageStart { stage, total } => {
                *b = Some(progress_bar(total, stage));
            }
            Event::Progress { done, message } => {
                if let Some(pb) = b.as_ref() {
                    pb.set_position(done);
                    if !message.is_empty() {
                        pb.set_message(message);
                    }
                }
            }
            Event::StageEnd { stage, seconds, note } => {
                if let Some(pb) = b.take() {
                    pb.finish_and_clear();
                }
                if !json {
                    println!("{stage:>10}  {seconds:>7.1} s  {note}");
                }
            }
        }
    })?;
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "\nonboarded `{}` in {:.1} s ({})",
        report.body,
        report.total_s,
        report.stages.iter().map(|s| format!("{} {:.0}%", s.stage, 100.0 * s.seconds / report.total_s)).collect::<Vec<_>>().join(", ")
    );
    print_eval(std::slice::from_ref(&report.eval));
    println!("\nverdict: {}", report.verdict());
    println!("plugin: {}\nreport: {}", report.plugin.display(), opts.out.join("report.md").display());
    Ok(())
}

/// Most pairs `kite plugin decode` decodes in one call.
const MAX_DECODE_EXAMPLES: usize = 100_000;

/// `kite plugin decode --examples`: a count in [1, MAX_DECODE_EXAMPLES].
fn decode_examples(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(v) if (1..=MAX_DECODE_EXAMPLES).contains(&v) => Ok(v),
        _ => Err(format!("expected a number of pairs in [1, {MAX_DECODE_EXAMPLES}], got `{s}`")),
    }
}

/// A `kite hand` duration: a finite number of seconds in (0, 3600], refused at
/// parse time, before the hand is touched.
fn hand_seconds(s: &str) -> std::result::Result<std::time::Duration, String> {
    let max = kite_wuji::backend::MAX_BENCH_DURATION;
    let v: f64 = s.parse().map_err(|_| format!("expected a number of seconds in (0, {}], got `{s}`", max.as_secs()))?;
    if !(v > 0.0 && v <= max.as_secs_f64()) {
        return Err(format!("expected a number of seconds in (0, {}], got {s}", max.as_secs()));
    }
    Ok(std::time::Duration::from_secs_f64(v))
}

/// A `kite hand` control rate, Hz, in [`kite_wuji::backend::MIN_RATE_HZ`, `MAX_RATE_HZ`].
fn hand_rate_hz(s: &str) -> std::result::Result<f64, String> {
    use kite_wuji::backend::{MAX_RATE_HZ, MIN_RATE_HZ};
    let v: f64 = s.parse().map_err(|_| format!("expected a rate in [{MIN_RATE_HZ}, {MAX_RATE_HZ}] Hz, got `{s}`"))?;
    if !(MIN_RATE_HZ..=MAX_RATE_HZ).contains(&v) {
        return Err(format!("expected a rate in [{MIN_RATE_HZ}, {MAX_RATE_HZ}] Hz, got {s}"));
    }
    Ok(v)
}

fn cli_hand(which: HandCmd, fake: bool, serial: Option<String>, body: &PathBuf, faults: &[kite_wuji::fake::TimedFault]) -> Result<()> {
    use kite_wuji::backend::{control_loop_timing_with, BackendConfig, HandBackend};
    use kite_wuji::fake::{FakeConfig, FakeHand, TimedFaultKind};
    use kite_wuji::safety::BodyLimits;
    if !faults.is_empty() && !fake {
        bail!("--fault injects faults into the simulated hand: it needs --fake");
    }
    let stall = faults.iter().filter(|f| f.kind == TimedFaultKind::Late).map(|f| f.at).min();
    if stall.is_some() && !matches!(which, HandCmd::Bench { .. }) {
        bail!("--fault late@T stalls the control loop of `kite hand bench`; the other hand commands send no stream of commands to stall");
    }
    let b = Embodiment::load(body)?;
    let limits = BodyLimits::new(b.model.layout.slots.iter().filter(|s| s.joint.is_some()).map(|s| (s.name.clone(), [s.lower, s.upper])));
    fn go<T: kite_wuji::transport::Transport + 'static>(
        which: HandCmd,
        t: T,
        limits: &BodyLimits,
        stall: Option<std::time::Duration>,
        start: &dyn Fn(),
    ) -> Result<()> {
        start();
        if let HandCmd::Bench { rate_hz, seconds } = which {
            let r = control_loop_timing_with(t, limits, rate_hz, seconds, stall)?;
            println!("{r}");
            return Ok(());
        }
        let mut hand = HandBackend::start(t, limits, BackendConfig::default())?;
        match which {
            HandCmd::Status => println!("{:#?}", hand.status()?),
            HandCmd::Limits => {
                for ((n, l), f) in hand.joint_names().iter().zip(hand.limits()).zip(hand.factory_limits()) {
                    println!("{n:<24} [{:>8.4}, {:>8.4}] rad   (factory [{:>8.4}, {:>8.4}])", l.lower_rad, l.upper_rad, f.lower_rad, f.upper_rad);
                }
            }
            HandCmd::Home { timeout_s } => println!("{:#?}", hand.home(timeout_s)?),
            HandCmd::Bench { .. } => unreachable!("handled above"),
        }
        hand.stop()?;
        Ok(())
    }
    if fake {
        let f = FakeHand::new(FakeConfig::default());
        go(which, f.transport(), &limits, stall, &|| f.schedule(faults))
    } else {
        let t = kite_wuji::usb::UsbTransport::open(&kite_wuji::usb::UsbFilter { serial, ..Default::default() })
            .context("opening the Wuji hand over USB (see plugins/wuji-hand/README.md for the udev rule); use --fake for the simulated hand")?;
        go(which, t, &limits, None, &|| {})
    }
}
