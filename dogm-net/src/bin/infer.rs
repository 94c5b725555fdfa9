//! `infer`: runs the hybrid DOGM (the conventional filter with a trained [`NetCorrector`]) over
//! one scene next to the conventional DOGM, and writes per keyframe the paper's Fig. 4 panels.
//!
//! ```text
//! cargo run --release -p dogm-net --bin infer -- --checkpoint DIR --dataroot D --scene NAME --out OUT
//! ```
//!
//! Two engines run on the same cycles with the same seed: the conventional DOGM (no corrector)
//! and the hybrid one (network + heuristic fusion, paper §III-B). At every keyframe, all in the
//! current ego-rotated view:
//! - *conventional*: the conventional DOGM's map;
//! - *network*: the network's own prediction in the hybrid run (softmax of the logits, before
//!   the fusion);
//! - *fused*: the hybrid DOGM's map after the fusion;
//! - *GT*: the labeler's ground truth (the conventional map corrected with the keyframe's boxes,
//!   paper §III-B.2; `[labeler]` config section), where the keyframe has boxes.
//!
//! Output layout (`--out OUT`):
//! ```text
//! OUT/config.toml                    the --config file (or the effective defaults)
//! OUT/run.json                       scene, checkpoint, grid, cycles, timings, mean accuracies
//! OUT/keyframes.json                 per keyframe: token, time, pose, files, accuracies vs GT
//! OUT/keyframes/NNN.png              conventional | network | fused | GT, forward up
//! OUT/keyframes/NNN.conventional.npy 4 × H × W float32 (U F S D), ego view
//! OUT/keyframes/NNN.network.npy      4 × H × W float32 class probabilities
//! OUT/keyframes/NNN.fused.npy        4 × H × W float32
//! OUT/keyframes/NNN.gt.npy           H × W uint8 labels (only where the keyframe has boxes)
//! OUT/scene.gif                      the keyframe panels, 500 ms per frame
//! ```
//!
//! The grid defaults to the checkpoint's (`config.json`); a `[grid]` section in `--config` that
//! differs is refused with the differences listed, as is a `[dogm] history_len` below the
//! network's K.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Parser;
use dogm_core::config::ConfigFile;
use dogm_core::corrector::Corrector;
use dogm_core::dataset::{DatasetConfig, NuScenes, scene_cycles, scene_keyframes};
use dogm_core::error::CorrectorError;
use dogm_core::filter::{Dogm, DogmConfig};
use dogm_core::grid::{DogMap, GridFrame, GridSpec, NUM_STATES, argmax_planes};
use dogm_core::npy::{write_chw_f32, write_dogmap, write_hw_u8};
use dogm_core::render::{
    Orientation, Palette, RenderOptions, compose_panels, render_labels, save_gif, save_png,
};
use dogm_net::{DeviceChoice, NetCorrector};
use indicatif::{ProgressBar, ProgressStyle};
use labeler::{Labeler, LabelerConfig};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde_json::json;

/// Colour scheme on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PaletteArg {
    /// Unknown gray, free green, static blue, dynamic yellow (paper Fig. 2).
    Paper,
    /// Unknown black, free dark gray, static light gray, dynamic white (paper Fig. 4).
    Grayscale,
}

#[derive(Debug, Parser)]
#[command(
    name = "infer",
    about = "Run the hybrid DOGM (network corrector + fusion) on a scene and write Fig.-4 panels"
)]
struct Args {
    /// Checkpoint directory (written by the trainer / `dogm_net::save_checkpoint`).
    #[arg(long)]
    checkpoint: PathBuf,
    /// Dataset root (overrides `[dataset] dataroot`).
    #[arg(long)]
    dataroot: Option<PathBuf>,
    /// Version folder, e.g. `v1.0-mini` (overrides `[dataset] version`).
    #[arg(long)]
    version: Option<String>,
    /// Scene name, e.g. `scene-0061`.
    #[arg(long)]
    scene: String,
    /// Output folder (created).
    #[arg(long)]
    out: PathBuf,
    /// Run config (TOML with `[grid]`, `[dataset]`, `[dogm]`, `[labeler]`); defaults when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Backend: flex | ndarray | wgpu (the latter two need the cargo features of that name).
    #[arg(long, default_value = "flex")]
    device: DeviceChoice,
    /// Stop after this many cycles.
    #[arg(long)]
    max_cycles: Option<usize>,
    /// Image colours (default: the grayscale of paper Fig. 4).
    #[arg(long, value_enum, default_value = "grayscale")]
    palette: PaletteArg,
    /// Pixels per cell in the images (default: about 400 pixels per panel side).
    #[arg(long)]
    scale: Option<u32>,
}

#[derive(serde::Serialize)]
struct EffectiveConfig<'a> {
    grid: &'a GridSpec,
    dataset: &'a DatasetConfig,
    dogm: &'a DogmConfig,
    labeler: &'a LabelerConfig,
}

/// Wraps the network corrector and keeps a copy of its last output (the "network" panel).
struct Recording<'a> {
    inner: &'a mut NetCorrector,
    last: Vec<f32>,
    calls: usize,
}

impl Corrector for Recording<'_> {
    fn history_len(&self) -> usize {
        self.inner.history_len()
    }

    fn correct(
        &mut self,
        spec: &GridSpec,
        stack: &[f32],
        probs_out: &mut [f32],
    ) -> Result<(), CorrectorError> {
        self.inner.correct(spec, stack, probs_out)?;
        self.last.clear();
        self.last.extend_from_slice(probs_out);
        self.calls += 1;
        Ok(())
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Fraction of cells where `a` and `b` agree.
fn agreement(a: &[u8], b: &[u8]) -> f64 {
    let same = a.iter().zip(b).filter(|(x, y)| x == y).count();
    same as f64 / a.len().max(1) as f64
}

fn rel(base: &Path, p: &Path) -> String {
    p.strip_prefix(base).unwrap_or(p).display().to_string()
}

fn main() -> Result<()> {
    dogm_core::io::init_tracing("info");
    run(Args::parse())
}

fn run(args: Args) -> Result<()> {
    let file = match &args.config {
        Some(p) => {
            ConfigFile::load(p).with_context(|| format!("loading config {}", p.display()))?
        }
        None => ConfigFile::empty(),
    };
    let ckpt_cfg = dogm_net::checkpoint::read_config(&args.checkpoint)
        .with_context(|| format!("reading checkpoint {}", args.checkpoint.display()))?;
    let k = ckpt_cfg.history_len;
    // The grid: the config's if it has one (checked against the checkpoint below), else the
    // checkpoint's.
    let spec: GridSpec = if file.table.contains_key("grid") {
        file.section("grid")?
    } else {
        ckpt_cfg.grid
    };
    spec.validate()
        .with_context(|| format!("[grid] of {}", file.path.display()))?;
    let mut dataset = DatasetConfig::from_config(&file)?;
    if let Some(d) = &args.dataroot {
        dataset.dataroot = d.clone();
    }
    if let Some(v) = &args.version {
        dataset.version = v.clone();
    }
    let dogm_cfg: DogmConfig = file.section("dogm")?;
    let params = dogm_cfg.validate()?;
    if params.history_len < k {
        bail!(
            "[dogm] history_len = {} keeps fewer maps than the network reads (K = {k})",
            params.history_len
        );
    }
    let lab_cfg: LabelerConfig = file.section(LabelerConfig::SECTION)?;
    let labeler = Labeler::new(lab_cfg.clone()).context("[labeler] config")?;

    // The config's [net.loss] decides the prior correction, as in the trainer and evaluator.
    let net_cfg: dogm_net::NetConfig = file.section("net")?;
    net_cfg
        .loss
        .validate()
        .with_context(|| format!("[net.loss] of {}", file.path.display()))?;
    let mut net = NetCorrector::from_checkpoint(&args.checkpoint, spec, k, args.device)
        .with_context(|| {
            format!(
                "loading checkpoint {} for a {}×{} grid with K = {k} on {}",
                args.checkpoint.display(),
                spec.side(),
                spec.side(),
                args.device
            )
        })?
        .with_loss_config(&net_cfg.loss);

    let db = NuScenes::load(&dataset.dataroot, &dataset.version).with_context(|| {
        format!(
            "loading nuScenes {} from {}",
            dataset.version,
            dataset.dataroot.display()
        )
    })?;
    let mut cycles = scene_cycles(&db, &args.scene, &dataset.cycle_config())
        .with_context(|| format!("building the cycles of scene {}", args.scene))?;
    if let Some(m) = args.max_cycles {
        cycles.truncate(m);
    }
    if cycles.is_empty() {
        bail!("scene {} has no radar cycles", args.scene);
    }
    let keyframes = scene_keyframes(&db, &args.scene)
        .with_context(|| format!("reading the keyframes of scene {}", args.scene))?;

    let out = &args.out;
    let kf_dir = out.join("keyframes");
    std::fs::create_dir_all(&kf_dir).with_context(|| format!("creating {}", kf_dir.display()))?;
    file.write_copy_or_effective(
        out,
        &EffectiveConfig {
            grid: &spec,
            dataset: &dataset,
            dogm: &dogm_cfg,
            labeler: &lab_cfg,
        },
        "infer",
    )?;

    let seed = params.seed;
    let mut conventional = Dogm::new(spec, params.clone())?;
    let mut hybrid = Dogm::new(spec, params)?;
    let mut rng_conv = Pcg64Mcg::seed_from_u64(seed);
    let mut rng_hyb = Pcg64Mcg::seed_from_u64(seed);
    let side = spec.side();
    let cells = spec.cells();
    let opts = RenderOptions {
        palette: match args.palette {
            PaletteArg::Paper => Palette::Paper,
            PaletteArg::Grayscale => Palette::Grayscale,
        },
        scale: args
            .scale
            .unwrap_or_else(|| (400 / side.max(1) as u32).max(1)),
        ..RenderOptions::default()
    };
    let orient = Orientation::EgoForwardUp;

    let bar = ProgressBar::new(cycles.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} infer {msg} [{bar:40}] {pos}/{len} cycles ({per_sec}, eta {eta})",
        )
        .context("progress bar template")?
        .progress_chars("=> "),
    );
    bar.set_message(args.scene.clone());

    let mut recorder = Recording {
        inner: &mut net,
        last: Vec::with_capacity(NUM_STATES * cells),
        calls: 0,
    };
    let blank = || {
        DogMap::filled(
            spec,
            GridFrame::World {
                origin_cell: [0, 0],
            },
            [0.25; 4],
        )
    };
    let (mut conv_view, mut fused_view) = (blank(), blank());
    let mut frames = Vec::new();
    let mut index = Vec::new();
    let mut corrector_ms = Vec::with_capacity(cycles.len());
    let mut total_ms = Vec::with_capacity(cycles.len());
    let mut acc_sums = [0.0f64; 3];
    let mut acc_n = 0usize;
    for (c, cycle) in cycles.iter().enumerate() {
        let what = || {
            format!(
                "cycle {c} (t = {} µs, sample_data {}) of scene {}",
                cycle.timestamp_us, cycle.sample_data_token, args.scene
            )
        };
        conventional
            .step(cycle, &mut rng_conv, None)
            .with_context(|| format!("conventional DOGM, {}", what()))?;
        hybrid
            .step(cycle, &mut rng_hyb, Some(&mut recorder))
            .with_context(|| format!("hybrid DOGM, {}", what()))?;
        corrector_ms.push(hybrid.timings().corrector_s * 1e3);
        total_ms.push(hybrid.timings().total_s * 1e3);
        bar.inc(1);
        let Some(token) = &cycle.keyframe_sample_token else {
            continue;
        };
        let i = index.len();
        let stem = format!("{i:03}");
        conventional.ego_view(&mut conv_view)?;
        hybrid.ego_view(&mut fused_view)?;
        let conv_labels = conv_view.argmax_states();
        let fused_labels = fused_view.argmax_states();
        let net_labels = argmax_planes(&recorder.last, cells);

        let conv_npy = kf_dir.join(format!("{stem}.conventional.npy"));
        write_dogmap(&conv_npy, &conv_view)?;
        let net_npy = kf_dir.join(format!("{stem}.network.npy"));
        write_chw_f32(&net_npy, [NUM_STATES, side, side], &recorder.last)?;
        let fused_npy = kf_dir.join(format!("{stem}.fused.npy"));
        write_dogmap(&fused_npy, &fused_view)?;

        // GT where the keyframe has boxes.
        let boxes: Vec<labeler::LabelBox> = keyframes
            .iter()
            .find(|kf| &kf.token == token)
            .map(|kf| {
                kf.annotations
                    .iter()
                    .map(|a| labeler::drive::annotation_box(a).footprint)
                    .collect()
            })
            .unwrap_or_default();
        let gt = if boxes.is_empty() {
            None
        } else {
            Some(
                labeler
                    .label_map_world_boxes(&conv_view, &boxes)
                    .with_context(|| format!("labelling keyframe {token}"))?,
            )
        };
        let gt_npy = kf_dir.join(format!("{stem}.gt.npy"));
        let conv_img = render_labels(&conv_labels, side, orient, &opts);
        let net_img = render_labels(&net_labels, side, orient, &opts);
        let fused_img = render_labels(&fused_labels, side, orient, &opts);
        let mut panels = vec![
            ("conventional", &conv_img),
            ("network", &net_img),
            ("fused", &fused_img),
        ];
        let gt_img;
        let mut accuracy = serde_json::Value::Null;
        if let Some(gt) = &gt {
            write_hw_u8(&gt_npy, [side, side], &gt.labels)?;
            gt_img = render_labels(&gt.labels, side, orient, &opts);
            panels.push(("GT", &gt_img));
            let acc = [
                agreement(&conv_labels, &gt.labels),
                agreement(&net_labels, &gt.labels),
                agreement(&fused_labels, &gt.labels),
            ];
            for (s, a) in acc_sums.iter_mut().zip(acc) {
                *s += a;
            }
            acc_n += 1;
            accuracy = json!({"conventional": acc[0], "network": acc[1], "fused": acc[2]});
        }
        let img = compose_panels(&panels);
        let png = kf_dir.join(format!("{stem}.png"));
        save_png(&png, &img)?;
        frames.push(img);
        index.push(json!({
            "index": i,
            "sample_token": token,
            "sample_data_token": cycle.sample_data_token,
            "timestamp_us": cycle.timestamp_us,
            "ego_pose": cycle.ego,
            "png": rel(out, &png),
            "conventional_npy": rel(out, &conv_npy),
            "network_npy": rel(out, &net_npy),
            "fused_npy": rel(out, &fused_npy),
            "gt_npy": gt.as_ref().map(|_| rel(out, &gt_npy)),
            "num_boxes": boxes.len(),
            "gt_stats": gt.as_ref().map(|g| &g.stats),
            "accuracy_vs_gt": accuracy,
        }));
    }
    bar.finish_and_clear();
    let corrector_calls = recorder.calls;

    let gif = out.join("scene.gif");
    if !frames.is_empty() {
        save_gif(&gif, &frames, 500)?;
    }
    let kf_json = out.join("keyframes.json");
    dogm_core::io::write_json_atomic(&kf_json, &index)
        .with_context(|| format!("writing {}", kf_json.display()))?;
    let mean = |s: f64| (acc_n > 0).then(|| s / acc_n as f64);
    let summary = json!({
        "scene": args.scene,
        "dataroot": dataset.dataroot,
        "version": dataset.version,
        "checkpoint": args.checkpoint,
        "device": args.device.name(),
        "history_len": k,
        "grid": spec,
        "cycles": cycles.len(),
        "corrector_calls": corrector_calls,
        "keyframes": index.len(),
        "keyframes_with_gt": acc_n,
        "median_ms": {
            "hybrid_corrector": median(corrector_ms),
            "hybrid_total": median(total_ms),
        },
        "mean_accuracy_vs_gt": {
            "conventional": mean(acc_sums[0]),
            "network": mean(acc_sums[1]),
            "fused": mean(acc_sums[2]),
        },
        "gif": if frames.is_empty() { None } else { Some(rel(out, &gif)) },
    });
    let run_json = out.join("run.json");
    dogm_core::io::write_json_atomic(&run_json, &summary)
        .with_context(|| format!("writing {}", run_json.display()))?;
    tracing::info!(
        scene = %args.scene,
        cycles = cycles.len(),
        keyframes = index.len(),
        out = %out.display(),
        "infer done"
    );
    Ok(())
}
