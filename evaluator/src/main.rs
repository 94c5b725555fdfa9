//! `evaluator`: the paper's Tables II–IV for the baseline DOGM and, with `--checkpoint`, the
//! hybrid (DOGM + learned corrector + Table I fusion), on the same scenes and ground truth.
//!
//! ```text
//! cargo run --release -p evaluator -- [--config configs/quick.toml] [--dataroot D] [--version V]
//!     [--split val] [--scene NAME]... [--max-scenes N]
//!     [--checkpoint DIR | --baseline-only | --oracle [--oracle-cells all|free,static,dynamic]]
//!     [--breakdown] [--device flex] [--out DIR]
//! ```
//!
//! Prints the tables (Markdown, the paper's numbers as labelled reference rows) and writes
//! `results.md`, `results.json`, `detections.json` (nuScenes submission format) and
//! `config.toml` into the output directory (`[eval].out_dir` unless `--out`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Parser;
use dogm_core::config::ConfigFile;
use dogm_core::corrector::Corrector;
use dogm_core::dataset::{DatasetConfig, NuScenes, split_scenes};
use dogm_core::filter::DogmConfig;
use dogm_core::grid::GridSpec;
use dogm_net::{DeviceChoice, NetCorrector};
use evaluator::breakdown::{breakdown_markdown, open_loop_breakdown};
use evaluator::oracle::{OracleCells, OracleCorrector};
use evaluator::runner::{RunSettings, evaluate_dataset};
use evaluator::{EvalConfig, EvalSetup, markdown, write_outputs};
use labeler::{Labeler, LabelerConfig};

/// Tables II–IV of Ronecker et al. 2024 for the baseline DOGM (and the hybrid with --checkpoint).
#[derive(Debug, Parser)]
#[command(name = "evaluator")]
struct Cli {
    /// Run config (TOML): sections [grid], [dataset], [dogm], [labeler], [eval].
    #[arg(long, default_value = "configs/quick.toml")]
    config: PathBuf,
    /// Dataset root (overrides `[dataset].dataroot`).
    #[arg(long)]
    dataroot: Option<PathBuf>,
    /// Dataset version folder (overrides `[dataset].version`).
    #[arg(long)]
    version: Option<String>,
    /// Split to evaluate (overrides `[eval].split`).
    #[arg(long)]
    split: Option<String>,
    /// Scene(s) to evaluate instead of the split (repeatable; overrides `[eval].scenes`).
    #[arg(long = "scene")]
    scenes: Vec<String>,
    /// Evaluate only the first N scenes.
    #[arg(long)]
    max_scenes: Option<usize>,
    /// Network checkpoint directory for the hybrid (default: the newest stage checkpoint of the
    /// trainer's run directory `[train].out_dir`, if there is one).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Evaluate the baseline only, even if a trained checkpoint exists.
    #[arg(long, conflicts_with = "checkpoint")]
    baseline_only: bool,
    /// Evaluate the hybrid with an oracle instead of a network: the labeler's ground truth at
    /// every cycle, one-hot, through the same Table I fusion (the ceiling of the hybrid).
    #[arg(long, conflicts_with_all = ["checkpoint", "baseline_only"])]
    oracle: bool,
    /// With --oracle: the cells it answers with the ground truth, by the DOGM's state there —
    /// `all`, or a comma list of `unknown`, `free`, `static`, `dynamic` (e.g. `dynamic`: the
    /// worth of correcting the DOGM's dynamic answers; `free,static`: of adding what it missed).
    /// Other cells get "unknown", which Table I never acts on.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "all",
        requires = "oracle"
    )]
    oracle_cells: Vec<OracleCellsArg>,
    /// Also write the open-loop breakdown of the network (`breakdown.md`, `breakdown.json`): the
    /// baseline map held fixed, the network's arg-max alone and fused by Table I, and observed
    /// cells grouped by (ground truth, baseline state, measurement within d_min). Needs a network.
    #[arg(long, conflicts_with_all = ["baseline_only", "oracle"])]
    breakdown: bool,
    /// Backend for the network: flex | ndarray | wgpu.
    #[arg(long, default_value = "flex")]
    device: String,
    /// Output directory (overrides `[eval].out_dir`).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// One value of `--oracle-cells`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum OracleCellsArg {
    All,
    Unknown,
    Free,
    Static,
    Dynamic,
}

/// `--oracle-cells` as the oracle's cell selection.
fn oracle_cells(args: &[OracleCellsArg]) -> OracleCells {
    use dogm_core::grid::CellState;
    if args.is_empty() || args.contains(&OracleCellsArg::All) {
        return OracleCells::ALL;
    }
    let states: Vec<CellState> = args
        .iter()
        .filter_map(|a| match a {
            OracleCellsArg::All => None,
            OracleCellsArg::Unknown => Some(CellState::Unknown),
            OracleCellsArg::Free => Some(CellState::Free),
            OracleCellsArg::Static => Some(CellState::Static),
            OracleCellsArg::Dynamic => Some(CellState::Dynamic),
        })
        .collect();
    OracleCells::only(&states)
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
        eprintln!("evaluator: error: {e:#}");
        std::process::exit(1);
    }
}

/// `[train].out_dir` of the config (the trainer's run directory; default `runs/quick`).
fn train_out_dir(file: &ConfigFile) -> PathBuf {
    let dir = file
        .table
        .get("train")
        .and_then(|t| t.get("out_dir"))
        .and_then(|v| v.as_str())
        .unwrap_or("runs/quick");
    PathBuf::from(dir)
}

/// The newest completed stage checkpoint of a trainer run directory, from its `progress.json`
/// (the trainer writes it atomically after each checkpoint, so it never names a partial one).
fn newest_checkpoint(run_dir: &Path) -> anyhow::Result<Option<PathBuf>> {
    let path = run_dir.join("progress.json");
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let name = v
        .get("stages")
        .and_then(|s| s.as_array())
        .and_then(|s| s.last())
        .and_then(|s| s.get("checkpoint"))
        .and_then(|c| c.as_str());
    Ok(name.map(|n| run_dir.join(n)))
}

/// A progress bar over `len` units (`{prefix} … {pos}/{len} {unit}, {msg}`).
fn progress_bar(len: usize, prefix: &'static str, unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{prefix}} {{bar:30}} {{pos}}/{{len}} {unit}, {{msg}} ({{elapsed}}, eta {{eta}})"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_prefix(prefix);
    bar
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let started = Instant::now();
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
    if let Some(d) = &cli.dataroot {
        dataset.dataroot = d.clone();
    }
    if let Some(v) = &cli.version {
        dataset.version = v.clone();
    }
    let dogm_cfg: DogmConfig = file.section("dogm")?;
    let params = dogm_cfg.validate()?;
    let lab_cfg: LabelerConfig = file.section(LabelerConfig::SECTION)?;
    lab_cfg.validate()?;
    let mut eval_cfg: EvalConfig = file.section(EvalConfig::SECTION)?;
    if let Some(s) = &cli.split {
        eval_cfg.split = s.clone();
    }
    if !cli.scenes.is_empty() {
        eval_cfg.scenes = cli.scenes.clone();
    }
    eval_cfg.validate()?;
    let out_dir = cli
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(&eval_cfg.out_dir));

    // The checkpoint: --checkpoint, else the newest stage of the trainer's run directory
    // (unless --baseline-only). The network loads first, so a bad checkpoint fails before any
    // long run.
    let checkpoint = match (&cli.checkpoint, cli.baseline_only || cli.oracle) {
        (Some(dir), _) => Some(dir.clone()),
        (None, true) => None,
        (None, false) => {
            let run_dir = train_out_dir(&file);
            let found = newest_checkpoint(&run_dir)?;
            match &found {
                Some(dir) => eprintln!(
                    "evaluator: hybrid with the newest checkpoint {}",
                    dir.display()
                ),
                None => eprintln!(
                    "evaluator: no trained checkpoint in {} (run `cargo run --release -p trainer` first, or pass --checkpoint DIR); evaluating the baseline only",
                    run_dir.display()
                ),
            }
            found
        }
    };
    let mut corrector = match &checkpoint {
        None => None,
        Some(dir) => {
            let device: DeviceChoice = cli
                .device
                .parse()
                .with_context(|| format!("--device {:?}", cli.device))?;
            let c = NetCorrector::from_checkpoint(dir, grid, dogm_cfg.history_len, device)
                .with_context(|| format!("loading checkpoint {}", dir.display()))?;
            let net_cfg: dogm_net::NetConfig = file.section("net")?;
            net_cfg
                .loss
                .validate()
                .with_context(|| format!("{}: section [net.loss]", cli.config.display()))?;
            Some(c.with_loss_config(&net_cfg.loss))
        }
    };

    if cli.breakdown && corrector.is_none() {
        bail!(
            "--breakdown needs a network: pass --checkpoint DIR or train one first (no checkpoint in {})",
            train_out_dir(&file).display()
        );
    }
    if !dataset.dataroot.is_dir() {
        bail!(
            "dataroot {} does not exist or is not a directory (pass --dataroot, or generate the synthetic dataset with `dogm synth`)",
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
    let mut names = if eval_cfg.scenes.is_empty() {
        split_scenes(&db, &eval_cfg.split)
            .with_context(|| format!("scenes of split {:?}", eval_cfg.split))?
    } else {
        eval_cfg.scenes.clone()
    };
    for n in &names {
        db.scene_index(n)
            .with_context(|| format!("scene {n:?} ({})", known_scenes(&db)))?;
    }
    if let Some(m) = cli.max_scenes {
        names.truncate(m);
    }
    if names.is_empty() {
        bail!(
            "no scenes to evaluate in {}/{} (split {:?})",
            dataset.dataroot.display(),
            dataset.version,
            eval_cfg.split
        );
    }
    let cells = oracle_cells(&cli.oracle_cells);
    let mut oracle = if cli.oracle {
        let lab = Labeler::new(lab_cfg.clone())
            .with_context(|| format!("{}: section [labeler]", cli.config.display()))?;
        eprintln!(
            "evaluator: hybrid with the oracle corrector (ground truth at every cycle, {})",
            cells.name()
        );
        Some(OracleCorrector::new(&db, lab).with_cells(cells))
    } else {
        None
    };
    let with_hybrid = corrector.is_some() || oracle.is_some();
    let runs_total = names.len() * if with_hybrid { 2 } else { 1 };
    let bar = progress_bar(runs_total, "evaluating", "scene runs");
    let setup = EvalSetup {
        class_prior: None,
        grid,
        eval: eval_cfg.clone(),
        labeler: lab_cfg,
        config_text: file.text.clone(),
        dataset: format!(
            "{}/{} ({})",
            dataset.dataroot.display(),
            dataset.version,
            if eval_cfg.scenes.is_empty() {
                format!("split {}", eval_cfg.split)
            } else {
                "selected scenes".to_owned()
            }
        ),
    };
    let cycle_cfg = dataset.cycle_config();
    let run_settings = RunSettings {
        cycle_cfg: &cycle_cfg,
        params: &params,
        seed: dogm_cfg.seed,
    };
    let results = evaluate_dataset(
        &db,
        &names,
        &setup,
        run_settings,
        match (&mut corrector, &mut oracle) {
            (Some(c), _) => Some(c as &mut dyn Corrector),
            (None, Some(o)) => Some(o as &mut dyn Corrector),
            (None, None) => None,
        },
        |scene, method| {
            bar.set_message(format!("{scene} {}", method.name()));
            bar.inc(1);
        },
    )?;
    bar.finish_and_clear();
    let breakdown = match (&mut corrector, cli.breakdown) {
        (Some(c), true) => {
            let bar = progress_bar(names.len(), "open-loop breakdown", "scenes");
            let b = open_loop_breakdown(&db, &names, &setup, run_settings, c, |scene| {
                bar.set_message(scene.to_owned());
                bar.inc(1);
            })?;
            bar.finish_and_clear();
            Some(b)
        }
        _ => None,
    };
    let mut results = results;
    if oracle.is_some() {
        let label = if cells.is_all() {
            "hybrid (oracle network)".to_owned()
        } else {
            format!("hybrid (oracle network, {})", cells.name())
        };
        if let Some(m) = results.methods.get_mut(1) {
            m.method = label.clone();
        }
        results.notes.push(format!(
            "{label}: the corrector is the labeler's ground truth at every DOGM cycle (boxes interpolated between keyframes, one-hot, confidence 1) through the Table I fusion: the ceiling of the hybrid, not a learned result{}",
            if cells.is_all() {
                String::new()
            } else {
                format!(
                    "; it answers on {} only and says \"unknown\" (no change) elsewhere",
                    cells.name()
                )
            }
        ));
    }

    std::fs::create_dir_all(&out_dir)
        .with_context(|| format!("creating output directory {}", out_dir.display()))?;
    file.write_copy(&out_dir)?;
    let mut written = write_outputs(&results, &out_dir)?;
    println!("{}", markdown(&results));
    if let Some(b) = &breakdown {
        let text = breakdown_markdown(b);
        println!("{text}");
        let md = out_dir.join("breakdown.md");
        dogm_core::io::write_atomic(&md, text.as_bytes())
            .with_context(|| format!("writing {}", md.display()))?;
        let js = out_dir.join("breakdown.json");
        dogm_core::io::write_json_atomic(&js, b)
            .with_context(|| format!("writing {}", js.display()))?;
        written.extend([md, js]);
    }
    println!(
        "evaluated {} scene(s), {} keyframe(s) in {:.1} s; wrote {}",
        results.scenes.len(),
        results.keyframes,
        started.elapsed().as_secs_f64(),
        written
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use dogm_core::grid::CellState;

    #[test]
    fn oracle_cells_maps_the_listed_states() {
        use OracleCellsArg::*;
        assert_eq!(
            oracle_cells(&[Free, Static]),
            OracleCells::only(&[CellState::Free, CellState::Static])
        );
        assert_eq!(
            oracle_cells(&[Dynamic]),
            OracleCells::only(&[CellState::Dynamic])
        );
        assert!(oracle_cells(&[Dynamic, All]).is_all(), "`all` wins");
        assert!(oracle_cells(&[]).is_all());
        assert!(!oracle_cells(&[Unknown]).answers(CellState::Free as u8));
    }
}
