//! `dogm run`: runs the DOGM over one scene and writes, per keyframe, the grid as `.npy`, a PNG
//! with the particles' velocities drawn, and the objects as JSON; plus an animated GIF of the
//! scene, the config it ran with, and a run summary.
//!
//! Output layout (`--out DIR`):
//! ```text
//! DIR/config.toml            the config file given (or the effective defaults)
//! DIR/run.json               cycles, keyframes, median stage timings, particle counts
//! DIR/keyframes.json         one entry per keyframe: index, sample token, time, ego pose, files
//! DIR/keyframes/NNN.npy      4 × H × W float32, channels U F S D, ego-rotated view
//!                            (a[s, iy, ix], ix forward, iy left; see dogm_core::npy)
//! DIR/keyframes/NNN.png      the same view in the paper colours, forward up, velocity arrows
//!                            in dynamic cells, particle marks
//! DIR/keyframes/NNN.objects.json   objects (world frame) of that keyframe
//! DIR/scene.gif              all keyframe images, 500 ms per frame
//! ```

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use dogm_core::config::ConfigFile;
use dogm_core::dataset::{DatasetConfig, NuScenes, scene_cycles};
use dogm_core::filter::{Dogm, DogmConfig, StageTimings};
use dogm_core::grid::{DogMap, GridFrame, GridSpec};
use dogm_core::npy::write_dogmap;
use dogm_core::render::{
    Palette, RenderOptions, overlay_particles, render_map, save_gif, save_png,
};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde_json::json;

/// Colour scheme on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PaletteArg {
    /// Unknown gray, free green, static blue, dynamic yellow (paper Fig. 2).
    Paper,
    /// Unknown black, free dark gray, static light gray, dynamic white (paper Fig. 4).
    Grayscale,
}

/// Arguments of `dogm run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Dataset root (overrides `[dataset] dataroot`).
    #[arg(long)]
    pub dataroot: Option<PathBuf>,
    /// Version folder, e.g. `v1.0-mini` (overrides `[dataset] version`).
    #[arg(long)]
    pub version: Option<String>,
    /// Scene name, e.g. `scene-0061`.
    #[arg(long)]
    pub scene: String,
    /// Output folder (created).
    #[arg(long)]
    pub out: PathBuf,
    /// Run config (TOML with `[grid]`, `[dataset]`, `[dogm]`); defaults when absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Stop after this many cycles.
    #[arg(long)]
    pub max_cycles: Option<usize>,
    /// Image colours.
    #[arg(long, value_enum, default_value = "paper")]
    pub palette: PaletteArg,
    /// Pixels per cell in the images (default: about 500 pixels per side).
    #[arg(long)]
    pub scale: Option<u32>,
}

#[derive(serde::Serialize)]
struct EffectiveConfig<'a> {
    grid: &'a GridSpec,
    dataset: &'a DatasetConfig,
    dogm: &'a DogmConfig,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs `dogm run`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let file = match &args.config {
        Some(p) => {
            ConfigFile::load(p).with_context(|| format!("loading config {}", p.display()))?
        }
        None => ConfigFile::empty(),
    };
    let spec: GridSpec = file.section("grid")?;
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

    let out = &args.out;
    let kf_dir = out.join("keyframes");
    std::fs::create_dir_all(&kf_dir).with_context(|| format!("creating {}", kf_dir.display()))?;
    file.write_copy_or_effective(
        out,
        &EffectiveConfig {
            grid: &spec,
            dataset: &dataset,
            dogm: &dogm_cfg,
        },
        "dogm run",
    )?;

    let seed = params.seed;
    let mut dogm = Dogm::new(spec, params)?;
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let side = spec.side() as u32;
    let opts = RenderOptions {
        palette: match args.palette {
            PaletteArg::Paper => Palette::Paper,
            PaletteArg::Grayscale => Palette::Grayscale,
        },
        scale: args.scale.unwrap_or_else(|| (500 / side.max(1)).max(1)),
        arrow_stride_cells: (spec.side() / 100).max(2),
        ..RenderOptions::default()
    };

    let bar = ProgressBar::new(cycles.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} dogm run {msg} [{bar:40}] {pos}/{len} cycles ({per_sec}, eta {eta})",
        )
        .context("progress bar template")?
        .progress_chars("=> "),
    );
    bar.set_message(args.scene.clone());

    let mut view = DogMap::filled(
        spec,
        GridFrame::World {
            origin_cell: [0, 0],
        },
        [0.25; 4],
    );
    let mut frames = Vec::new();
    let mut index = Vec::new();
    let mut timings: Vec<StageTimings> = Vec::with_capacity(cycles.len());
    let mut particle_counts = Vec::with_capacity(cycles.len());
    for (k, cycle) in cycles.iter().enumerate() {
        dogm.step(cycle, &mut rng, None).with_context(|| {
            format!(
                "cycle {k} (t = {} µs, sample_data {}) of scene {}",
                cycle.timestamp_us, cycle.sample_data_token, args.scene
            )
        })?;
        timings.push(dogm.timings());
        particle_counts.push(dogm.particles().len() as f64);
        if let Some(token) = &cycle.keyframe_sample_token {
            let i = index.len();
            let stem = format!("{i:03}");
            dogm.ego_view(&mut view)?;
            let npy = kf_dir.join(format!("{stem}.npy"));
            write_dogmap(&npy, &view)?;
            let mut img = render_map(&view, &opts);
            overlay_particles(&mut img, &view, dogm.particles(), 3000, &opts);
            let png = kf_dir.join(format!("{stem}.png"));
            save_png(&png, &img)?;
            frames.push(img);
            let objects = dogm
                .objects()
                .with_context(|| format!("clustering keyframe {token}"))?;
            let obj_path = kf_dir.join(format!("{stem}.objects.json"));
            dogm_core::io::write_json_atomic(
                &obj_path,
                &json!({
                    "sample_token": token,
                    "timestamp_us": cycle.timestamp_us,
                    "ego_pose": cycle.ego,
                    "frame": "world",
                    "objects": objects,
                }),
            )
            .with_context(|| format!("writing {}", obj_path.display()))?;
            index.push(json!({
                "index": i,
                "sample_token": token,
                "sample_data_token": cycle.sample_data_token,
                "timestamp_us": cycle.timestamp_us,
                "ego_pose": cycle.ego,
                "npy": rel(out, &npy),
                "png": rel(out, &png),
                "objects": rel(out, &obj_path),
                "num_objects": objects.len(),
                "num_particles": dogm.particles().len(),
            }));
        }
        bar.inc(1);
    }
    bar.finish_and_clear();

    let gif = out.join("scene.gif");
    if !frames.is_empty() {
        save_gif(&gif, &frames, 500)?;
    }
    let kf_json = out.join("keyframes.json");
    dogm_core::io::write_json_atomic(&kf_json, &index)
        .with_context(|| format!("writing {}", kf_json.display()))?;
    let ms = |f: fn(&StageTimings) -> f64| median(timings.iter().map(f).collect()) * 1e3;
    let summary = json!({
        "scene": args.scene,
        "dataroot": dataset.dataroot,
        "version": dataset.version,
        "cycles": cycles.len(),
        "keyframes": index.len(),
        "grid": spec,
        "median_ms": {
            "shift": ms(|t| t.shift_s),
            "particle_predict": ms(|t| t.particle_predict_s),
            "ism": ms(|t| t.ism_s),
            "update": ms(|t| t.update_s),
            "particle_update": ms(|t| t.particle_update_s),
            "total": ms(|t| t.total_s),
        },
        "particles_median": median(particle_counts.clone()),
        "particles_max": particle_counts.iter().copied().fold(0.0, f64::max),
        "gif": if frames.is_empty() { None } else { Some(rel(out, &gif)) },
    });
    let run_json = out.join("run.json");
    dogm_core::io::write_json_atomic(&run_json, &summary)
        .with_context(|| format!("writing {}", run_json.display()))?;
    tracing::info!(
        scene = %args.scene,
        cycles = cycles.len(),
        keyframes = index.len(),
        median_total_ms = ms(|t| t.total_s),
        out = %out.display(),
        "dogm run done"
    );
    Ok(())
}

fn rel(base: &Path, p: &Path) -> String {
    p.strip_prefix(base).unwrap_or(p).display().to_string()
}
