//! `labeler`: ground-truth DOGMaps for one scene.
//!
//! ```text
//! labeler --dataroot D --version V --scene NAME --out DIR [--config F]
//! ```
//!
//! Runs the conventional DOGM over the scene (config sections `[grid]`, `[dataset]`, `[dogm]`),
//! labels every keyframe's map with the keyframe's boxes (`[labeler]`), and writes to DIR:
//! - `kfNNN_gt.npy` — GT hard labels, `uint8 (side, side)`;
//! - `kfNNN_dogm.npy` — the DOGMap it corrected, `float32 (4, side, side)`;
//! - `kfNNN.png` — DOGMap | GT side by side (paper Fig. 2 colours);
//! - `labels.json` — scene, dataset, the labeler config (incl. the NaN-velocity policy), and per
//!   keyframe its sample token, time, ego pose, counts and file names;
//! - `config.toml` — the config file the run used.

use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Parser;
use dogm_core::config::ConfigFile;
use dogm_core::dataset::{DatasetConfig, NuScenes};
use dogm_core::filter::DogmConfig;
use dogm_core::grid::GridSpec;
use labeler::drive::{DriveOptions, run_scene};
use labeler::output::{side_by_side, write_labels_npy, write_map_npy, write_png};
use labeler::{Labeler, LabelerConfig};

/// Ground-truth DOGMaps from projected boxes (paper §III-B.2) for one scene.
#[derive(Debug, Parser)]
#[command(name = "labeler")]
struct Cli {
    /// Dataset root (overrides `[dataset].dataroot`).
    #[arg(long)]
    dataroot: Option<PathBuf>,
    /// Dataset version folder, e.g. `v1.0-mini` (overrides `[dataset].version`).
    #[arg(long)]
    version: Option<String>,
    /// Scene name, e.g. `scene-0103`.
    #[arg(long)]
    scene: String,
    /// Output directory (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Run config (TOML).
    #[arg(long, default_value = "configs/quick.toml")]
    config: PathBuf,
}

/// "known: a, b, …" (at most 12 names), for unknown-scene messages.
fn known_scenes(db: &NuScenes) -> String {
    let names = db.scene_names();
    match names.len() {
        0 => "the dataset has no scenes".to_owned(),
        n if n <= 12 => format!("known: {}", names.join(", ")),
        n => format!("known: {}, … ({n} scenes)", names[..12].join(", ")),
    }
}

fn main() {
    dogm_core::io::init_tracing("warn");
    if let Err(e) = run(Cli::parse()) {
        eprintln!("labeler: error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let file = ConfigFile::load(&cli.config).with_context(|| {
        format!(
            "loading config {} (pass --config FILE)",
            cli.config.display()
        )
    })?;
    let grid: GridSpec = file.section("grid")?;
    grid.validate()
        .with_context(|| format!("{}: section [grid]", cli.config.display()))?;
    let mut dataset = DatasetConfig::from_config(&file)?;
    if let Some(d) = cli.dataroot {
        dataset.dataroot = d;
    }
    if let Some(v) = cli.version {
        dataset.version = v;
    }
    let dogm_cfg: DogmConfig = file.section("dogm")?;
    let params = dogm_cfg.validate()?;
    let lab_cfg: LabelerConfig = file.section(LabelerConfig::SECTION)?;
    let labeler = Labeler::new(lab_cfg.clone())?;

    if !dataset.dataroot.is_dir() {
        bail!(
            "dataroot {} does not exist or is not a directory",
            dataset.dataroot.display()
        );
    }
    let db = NuScenes::load(&dataset.dataroot, &dataset.version).with_context(|| {
        format!(
            "loading nuScenes tables from {}/{}",
            dataset.dataroot.display(),
            dataset.version
        )
    })?;
    db.scene_index(&cli.scene)
        .with_context(|| format!("scene {:?} ({})", cli.scene, known_scenes(&db)))?;

    let bar = indicatif::ProgressBar::new(0).with_message(format!("DOGM over {}", cli.scene));
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg} {bar:40} {pos}/{len} cycles ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let snaps = run_scene(
        &db,
        &cli.scene,
        &dataset.cycle_config(),
        grid,
        &params,
        dogm_cfg.seed,
        None,
        DriveOptions {
            keep_maps: true,
            objects: false,
            ..DriveOptions::default()
        },
        |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    )
    .with_context(|| format!("running the DOGM over {}", cli.scene))?;
    bar.finish_and_clear();

    std::fs::create_dir_all(&cli.out)
        .with_context(|| format!("creating output directory {}", cli.out.display()))?;
    file.write_copy(&cli.out)?;
    let mut records = Vec::with_capacity(snaps.len());
    for (k, s) in snaps.iter().enumerate() {
        let Some(map) = &s.map else {
            bail!("internal: keyframe {} has no map", s.sample_token);
        };
        let gt = labeler
            .label_states_world(
                &map.spec,
                &map.frame,
                &s.labels,
                s.boxes.iter().map(|b| &b.footprint),
            )
            .with_context(|| format!("labelling keyframe {}", s.sample_token))?;
        let stem = format!("kf{k:03}");
        let gt_file = format!("{stem}_gt.npy");
        let map_file = format!("{stem}_dogm.npy");
        let png_file = format!("{stem}.png");
        write_labels_npy(&cli.out.join(&gt_file), &grid, &gt.labels)?;
        write_map_npy(&cli.out.join(&map_file), map)?;
        write_png(
            &cli.out.join(&png_file),
            &side_by_side(
                &grid,
                &map.frame,
                &[("DOGM", &s.labels), ("ground truth", &gt.labels)],
            )?,
        )?;
        records.push(serde_json::json!({
            "index": k,
            "sample_token": s.sample_token,
            "timestamp_us": s.timestamp_us,
            "ego": s.ego,
            "frame": map.frame,
            "stats": gt.stats,
            "gt": gt_file,
            "dogm": map_file,
            "png": png_file,
        }));
    }
    let meta = serde_json::json!({
        "scene": cli.scene,
        "dataroot": dataset.dataroot,
        "version": dataset.version,
        "grid": grid,
        "labeler": lab_cfg,
        "nan_velocity": lab_cfg.nan_velocity,
        "png": "left: DOGMap hard labels, right: ground truth; unknown gray, free green, static blue, dynamic yellow; world frame, x (east) to the right, y (north) up",
        "keyframes": records,
    });
    let meta_path = cli.out.join("labels.json");
    dogm_core::io::write_json_atomic(&meta_path, &meta)
        .with_context(|| format!("writing {}", meta_path.display()))?;
    println!(
        "labeled {} keyframe(s) of {} into {}",
        snaps.len(),
        cli.scene,
        cli.out.display()
    );
    Ok(())
}
