//! The incremental training run: setup validation, the stage loop, checkpoints, `--resume`.
//!
//! Run directory (`[train].out_dir`):
//! - `config.toml` — the config that produced it;
//! - `stage-NN/` — the checkpoint after stage NN (dogm-net format, written atomically);
//! - `progress.json` — completed stages and their validation metrics (written atomically after
//!   each checkpoint, so it never points at a half-written stage);
//! - `metrics.csv` — one row per epoch (`kind = train`) and per stage validation (`kind = val`);
//! - `loss.png`, `val_iou.png` — the curves (see [`crate::plot`]).
//!
//! Resume: the stages listed in `progress.json` are not retrained. Their data is regenerated —
//! stage k's data depends only on the seed and the stage k−1 checkpoint, both on disk — to rebuild
//! the replay buffer exactly, then training continues with the first unfinished stage. Every
//! random stream (segment particles, replay thinning, epoch order, crops, the device RNG for
//! weight init and dropout) is seeded per stage, so a resumed run equals an uninterrupted one.

use std::path::{Path, PathBuf};
use std::time::Instant;

use dogm_core::config::ConfigFile;
use dogm_core::corrector::Corrector;
use dogm_core::dataset::{DatasetConfig, NuScenes, split_scenes};
use dogm_core::filter::{DogmConfig, DogmParams};
use dogm_core::grid::GridSpec;
use dogm_net::{
    Augmenter, Batch, CheckpointMetadata, ClassWeights, CropSampler, DeviceChoice, DogmUNet,
    LabelCounts, NetConfig, NetCorrector, Sample as NetSample, TrainState, load_checkpoint,
    save_checkpoint,
};
use evaluator::runner::{RunSettings, evaluate_dataset};
use evaluator::{EvalConfig, EvalSetup, Method};
use labeler::{Labeler, LabelerConfig};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;
use crate::datagen::{GenContext, label_shares, stage_samples};
use crate::error::TrainError;
use crate::replay::ReplayBuffer;

/// Everything a run reads from its config, validated before any work starts.
#[derive(Debug, Clone)]
pub struct RunSetup {
    /// The config file (its text is copied into the run directory).
    pub file: ConfigFile,
    /// `[grid]`.
    pub grid: GridSpec,
    /// `[dataset]`.
    pub dataset: DatasetConfig,
    /// `[dogm]`.
    pub dogm: DogmConfig,
    /// `[dogm]`, validated.
    pub params: DogmParams,
    /// `[labeler]`.
    pub labeler: LabelerConfig,
    /// `[net]`.
    pub net: NetConfig,
    /// `[train]`.
    pub train: TrainConfig,
    /// `[eval]` (validation metrics).
    pub eval: EvalConfig,
    /// The device.
    pub device: DeviceChoice,
}

fn invalid(key: &str, message: String) -> dogm_core::error::ConfigError {
    dogm_core::error::ConfigError::Invalid {
        key: key.to_owned(),
        message,
    }
}

impl RunSetup {
    /// Reads and validates every section the run uses. Errors name the file and the key.
    pub fn from_file(file: ConfigFile) -> Result<Self, TrainError> {
        let grid: GridSpec = file.section("grid")?;
        grid.validate()
            .map_err(|e| invalid("grid", format!("{}: {e}", file.path.display())))?;
        let dataset = DatasetConfig::from_config(&file)?;
        let dogm: DogmConfig = file.section("dogm")?;
        let params = dogm.validate()?;
        let labeler: LabelerConfig = file.section(LabelerConfig::SECTION)?;
        labeler.validate()?;
        let net: NetConfig = file.section("net")?;
        net.validate()?;
        let train: TrainConfig = file.section("train")?;
        train.validate()?;
        let eval: EvalConfig = file.section(EvalConfig::SECTION)?;
        eval.validate()?;
        if net.arch.history_len != dogm.history_len {
            return Err(invalid(
                "net.arch.history_len",
                format!(
                    "{}: the network reads K = {} maps but [dogm] history_len keeps {}; set both to the same K",
                    file.path.display(),
                    net.arch.history_len,
                    dogm.history_len
                ),
            )
            .into());
        }
        let device: DeviceChoice = train
            .device
            .parse()
            .map_err(|e: dogm_net::DeviceError| invalid("train.device", e.to_string()))?;
        Ok(RunSetup {
            file,
            grid,
            dataset,
            dogm,
            params,
            labeler,
            net,
            train,
            eval,
            device,
        })
    }
}

/// Options that are not part of the experiment (they do not change its result).
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Continue the run in `out_dir` from its last completed stage.
    pub resume: bool,
    /// Delete an existing run directory first.
    pub overwrite: bool,
    /// Stop with [`TrainError::Interrupted`] after this many optimisation steps (tests).
    pub interrupt_after_steps: Option<u64>,
    /// Show progress bars.
    pub progress: bool,
}

/// Validation metrics of one stage (hybrid on the val split; the baseline for reference).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// Stage (1-based).
    pub stage: usize,
    /// Segment length (s).
    pub segment_s: f64,
    /// Samples the stage added / the buffer held while training.
    pub new_samples: usize,
    /// Samples trained on.
    pub buffer_samples: usize,
    /// Mean training loss of the last epoch.
    pub train_loss: f64,
    /// Hybrid IoU free / static / dynamic / mean (Table II), val split.
    pub val_iou: [Option<f64>; 4],
    /// Baseline IoU on the same scenes.
    pub baseline_iou: [Option<f64>; 4],
    /// Hybrid dynamic mAP (Table III), val split.
    pub val_dynamic_map: f64,
    /// Baseline dynamic mAP.
    pub baseline_dynamic_map: f64,
    /// Wall time of data generation, training and validation (s).
    pub seconds: [f64; 3],
    /// Checkpoint directory name.
    pub checkpoint: String,
}

/// `progress.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// Completed stages, in order.
    pub stages: Vec<StageRecord>,
}

/// What a finished run reports.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// The run directory.
    pub out_dir: PathBuf,
    /// Every stage's record.
    pub progress: Progress,
}

/// Name of a stage's checkpoint directory.
pub fn stage_dir_name(stage: usize) -> String {
    format!("stage-{stage:02}")
}

/// The newest complete checkpoint of a run directory (from its `progress.json`).
pub fn newest_checkpoint(out_dir: &Path) -> Result<Option<PathBuf>, TrainError> {
    let p = read_progress(out_dir)?;
    Ok(p.stages.last().map(|s| out_dir.join(&s.checkpoint)))
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn read_progress(out_dir: &Path) -> Result<Progress, TrainError> {
    let path = out_dir.join("progress.json");
    match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str(&text).map_err(|e| TrainError::RunDir {
            path: out_dir.to_path_buf(),
            message: format!("progress.json is not valid: {e}"),
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(Progress::default()),
        Err(e) => Err(io_err(&path)(e)),
    }
}

fn mix(seed: u64, stage: usize, salt: u64) -> u64 {
    (seed ^ salt.rotate_left(29))
        .wrapping_mul(0x9e37_79b9_7f4a_7c15)
        .wrapping_add(stage as u64)
}

fn bar(total: u64, prefix: &str, show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix:>12} {bar:30} {pos}/{len} {msg} ({elapsed}, eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_prefix(prefix.to_owned());
    b
}

/// Loads the dataset (generating the embedded synthetic default first when it is absent).
pub fn open_dataset(setup: &RunSetup, progress: bool) -> Result<NuScenes, TrainError> {
    let root = &setup.dataset.dataroot;
    let synth: dogm_core::synth::SynthConfig = setup.file.section("synth")?;
    if synth.version() == setup.dataset.version
        && !dogm_core::synth::is_complete(root, &setup.dataset.version)
    {
        tracing::info!(
            "dataset {}/{} not found: generating the synthetic dataset",
            root.display(),
            setup.dataset.version
        );
        dogm_core::synth::generate(root, &synth, progress)?;
    }
    if !root.is_dir() {
        return Err(TrainError::Data(format!(
            "dataroot {} does not exist (set [dataset] dataroot or pass --dataroot)",
            root.display()
        )));
    }
    Ok(NuScenes::load(root, &setup.dataset.version)?)
}

/// The scenes of a split; an empty or missing split is an error naming the dataroot.
pub fn split_names(
    db: &NuScenes,
    setup: &RunSetup,
    split: &str,
    key: &str,
) -> Result<Vec<String>, TrainError> {
    let names = split_scenes(db, split).map_err(|e| {
        TrainError::Data(format!(
            "{}/{}: no usable split {split:?} ({key}): {e}",
            setup.dataset.dataroot.display(),
            setup.dataset.version
        ))
    })?;
    if names.is_empty() {
        return Err(TrainError::Data(format!(
            "{}/{}: split {split:?} ({key}) has no scenes",
            setup.dataset.dataroot.display(),
            setup.dataset.version
        )));
    }
    Ok(names)
}

/// Runs (or resumes) the whole incremental training.
pub fn run(setup: &RunSetup, opts: &RunOptions) -> Result<RunSummary, TrainError> {
    let out_dir = PathBuf::from(&setup.train.out_dir);
    // The data first: a dataroot without the splits fails before the run directory is touched.
    let db = open_dataset(setup, opts.progress)?;
    let train_names = split_names(&db, setup, &setup.train.train_split, "train.train_split")?;
    let mut val_names = split_names(&db, setup, &setup.train.val_split, "train.val_split")?;
    if setup.train.max_val_scenes > 0 {
        val_names.truncate(setup.train.max_val_scenes);
    }
    // Everything else that can reject the config before the run directory is written.
    let labeler = Labeler::new(setup.labeler.clone())?;
    let device = setup.device.device()?;
    let mut progress = prepare_run_dir(&out_dir, setup, opts)?;
    if progress.stages.len() == setup.train.stages_s.len() {
        if opts.progress {
            eprintln!(
                "trainer: {} already holds all {} stages of this config; nothing to do (--overwrite starts over)",
                out_dir.display(),
                progress.stages.len()
            );
        }
        return Ok(RunSummary { out_dir, progress });
    }
    let cycle_cfg = setup.dataset.cycle_config();
    let k = setup.net.arch.history_len;
    let ctx = GenContext {
        db: &db,
        cycle_cfg: &cycle_cfg,
        spec: setup.grid,
        params: &setup.params,
        labeler: &labeler,
        history_len: k,
        seed: setup.train.seed,
        dense_stride: setup
            .train
            .dense_supervision
            .then_some(setup.train.dense_stride_cycles),
    };
    let done = progress.stages.len();
    let mut log = crate::log::MetricsLog::open(&out_dir, done)?;
    let mut replay = ReplayBuffer::default();
    // The previous stage's network and the class weights it was trained with.
    let mut prev_model: Option<(DogmUNet, ClassWeights)> = None;
    let mut steps_this_run = 0u64;
    let cycles_per_scene = |name: &String| -> u64 {
        dogm_core::dataset::scene_cycles(&db, name, &cycle_cfg)
            .map(|c| c.len() as u64)
            .unwrap_or(0)
    };
    let train_cycles: u64 = train_names.iter().map(cycles_per_scene).sum();

    for (si, &segment_s) in setup.train.stages_s.iter().enumerate() {
        let stage = si + 1;
        let t_gen = Instant::now();
        // 1. Data: the DOGM with the stage k−1 network in the loop.
        let correctors: Vec<Option<Box<dyn Corrector>>> = train_names
            .iter()
            .map(|_| {
                prev_model.as_ref().map(|(m, w)| {
                    Box::new(make_corrector(setup, m.clone(), w, &device)) as Box<dyn Corrector>
                })
            })
            .collect();
        let gen_bar = bar(train_cycles, &format!("stage {stage} data"), opts.progress);
        gen_bar.set_message(format!("{segment_s} s segments"));
        let mut samples =
            stage_samples(&ctx, &train_names, stage, segment_s, correctors, &gen_bar)?;
        gen_bar.finish_and_clear();
        let cap = setup.train.max_samples_per_stage;
        if cap > 0 && samples.len() > cap {
            let stride = samples.len() as f64 / cap as f64;
            samples = (0..cap)
                .filter_map(|i| samples.get((i as f64 * stride) as usize).cloned())
                .collect();
        }
        if samples.is_empty() {
            return Err(TrainError::Data(format!(
                "stage {stage}: the train split produced no keyframe samples"
            )));
        }
        let new_samples = samples.len();
        let shares = label_shares(&samples);
        let mut replay_rng = rand_pcg::Pcg64::seed_from_u64(mix(setup.train.seed, stage, 1));
        replay.add_stage(samples, setup.train.replay_keep, &mut replay_rng);
        let gen_s = t_gen.elapsed().as_secs_f64();
        tracing::info!(
            "stage {stage}: {new_samples} samples ({:.1} s), buffer {}, labels U/F/S/D = {:.3}/{:.3}/{:.3}/{:.4}",
            gen_s,
            replay.len(),
            shares[0],
            shares[1],
            shares[2],
            shares[3]
        );

        if stage <= done {
            // Already trained in an earlier invocation: take its checkpoint and go on.
            let dir = out_dir.join(stage_dir_name(stage));
            let loaded = load_checkpoint(&dir, &device)?;
            let weights =
                loaded
                    .metadata
                    .class_weights
                    .clone()
                    .ok_or_else(|| TrainError::RunDir {
                        path: dir.clone(),
                        message: "checkpoint metadata has no class weights".into(),
                    })?;
            prev_model = Some((loaded.model, weights));
            continue;
        }

        // 2. Train on the replay buffer.
        let t_train = Instant::now();
        let mut counts = LabelCounts::default();
        for s in replay.samples() {
            counts.add(&s.target)?;
        }
        let weights = ClassWeights::from_counts(&counts, &setup.net.loss);
        let stage_seed = mix(setup.train.seed, stage, 2);
        let mut state = match prev_model.take() {
            None => TrainState::new(&setup.net.arch, weights.clone(), &device, stage_seed)?,
            Some((m, _)) => {
                let s = TrainState::from_model(m, weights.clone(), &device);
                s.device.seed(stage_seed);
                s
            }
        };
        let channels = 4 * k;
        let side = setup.grid.side();
        let mut crops = CropSampler::new(
            if setup.train.crop_cells == 0 {
                side
            } else {
                setup.train.crop_cells
            },
            mix(setup.train.seed, stage, 3),
        );
        let mut augmenter = Augmenter::new(setup.train.augment, mix(setup.train.seed, stage, 4));
        let mut last_loss = f64::NAN;
        for epoch in 1..=setup.train.epochs_per_stage {
            let t_epoch = Instant::now();
            let mut order: Vec<usize> = (0..replay.len()).collect();
            let mut order_rng =
                rand_pcg::Pcg64::seed_from_u64(mix(setup.train.seed, stage, 100 + epoch as u64));
            order.shuffle(&mut order_rng);
            let batches = order.chunks(setup.train.batch_size).count() as u64;
            let ep_bar = bar(batches, &format!("stage {stage} ep {epoch}"), opts.progress);
            let mut loss_sum = 0.0f64;
            let mut n_batches = 0usize;
            for chunk in order.chunks(setup.train.batch_size) {
                let views: Vec<NetSample<'_>> = chunk
                    .iter()
                    .map(|&i| {
                        let s = &replay.samples()[i];
                        NetSample {
                            stack: &s.stack,
                            target: &s.target,
                        }
                    })
                    .collect();
                let mut batch: Batch = if crops.crop_side >= side {
                    Batch::from_samples(&views, channels, side)?
                } else {
                    crops.batch(&views, channels, side)?
                };
                augmenter.apply(&mut batch);
                let loss = match state.step(&batch, setup.train.learning_rate) {
                    Ok(l) => l,
                    // A crop of only unknown cells has nothing to learn from: skip it.
                    Err(dogm_net::NetError::EmptyLoss) => {
                        ep_bar.inc(1);
                        continue;
                    }
                    Err(e) => return Err(e.into()),
                };
                loss_sum += f64::from(loss);
                n_batches += 1;
                steps_this_run += 1;
                ep_bar.inc(1);
                ep_bar.set_message(format!(
                    "loss {:.4}, {:.1} samples/s",
                    loss_sum / n_batches as f64,
                    (n_batches * setup.train.batch_size) as f64
                        / t_epoch.elapsed().as_secs_f64().max(1e-9)
                ));
                if opts.interrupt_after_steps == Some(steps_this_run) {
                    ep_bar.abandon();
                    return Err(TrainError::Interrupted {
                        steps: steps_this_run,
                    });
                }
            }
            ep_bar.finish_and_clear();
            if n_batches == 0 {
                // Not a loss of 0: nothing was trained (every crop held only unknown cells).
                return Err(TrainError::Data(format!(
                    "stage {stage}, epoch {epoch}: every batch was skipped because no cell has a \
                     known label (all unknown); nothing to train on"
                )));
            }
            last_loss = loss_sum / n_batches as f64;
            let secs = t_epoch.elapsed().as_secs_f64();
            log.train_row(
                stage,
                segment_s,
                epoch,
                last_loss,
                replay.len(),
                replay.len() as f64 / secs.max(1e-9),
                secs,
            )?;
        }
        let train_s = t_train.elapsed().as_secs_f64();

        // 3. Validate the hybrid (and the baseline, for reference) on the val split.
        let t_val = Instant::now();
        let model = state.inference_model();
        let mut corrector = make_corrector(setup, model.clone(), &weights, &device);
        let eval_setup = EvalSetup {
            class_prior: None,
            grid: setup.grid,
            eval: setup.eval.clone(),
            labeler: setup.labeler.clone(),
            config_text: setup.file.text.clone(),
            dataset: format!(
                "{}/{} ({})",
                setup.dataset.dataroot.display(),
                setup.dataset.version,
                setup.train.val_split
            ),
        };
        let val_bar = bar(
            2 * val_names.len() as u64,
            &format!("stage {stage} val"),
            opts.progress,
        );
        let results = evaluate_dataset(
            &db,
            &val_names,
            &eval_setup,
            RunSettings {
                cycle_cfg: &cycle_cfg,
                params: &setup.params,
                seed: setup.dogm.seed,
            },
            Some(&mut corrector),
            |_, _| val_bar.inc(1),
        )?;
        val_bar.finish_and_clear();
        let pick = |m: Method| results.methods.iter().find(|r| r.method == m.name());
        let (Some(base), Some(hyb)) = (pick(Method::Baseline), pick(Method::Hybrid)) else {
            return Err(TrainError::Data(
                "validation returned no hybrid results".into(),
            ));
        };
        let val_s = t_val.elapsed().as_secs_f64();
        let record = StageRecord {
            stage,
            segment_s,
            new_samples,
            buffer_samples: replay.len(),
            train_loss: last_loss,
            val_iou: hyb.grid.iou.columns(),
            baseline_iou: base.grid.iou.columns(),
            val_dynamic_map: hyb.detection.map,
            baseline_dynamic_map: base.detection.map,
            seconds: [gen_s, train_s, val_s],
            checkpoint: stage_dir_name(stage),
        };
        log.val_row(&record)?;

        // 4. Checkpoint, then progress (so progress never names a missing checkpoint).
        let mut metadata = CheckpointMetadata {
            stage: Some(stage as u32),
            segment_s: Some(segment_s),
            class_weights: Some(weights.clone()),
            dataset: eval_setup.dataset.clone(),
            steps: state.steps,
            ..CheckpointMetadata::default()
        };
        metadata.metrics.insert("train_loss".into(), last_loss);
        for (name, v) in ["iou_free", "iou_static", "iou_dynamic", "miou"]
            .iter()
            .zip(record.val_iou)
        {
            if let Some(v) = v {
                metadata.metrics.insert(format!("val_{name}"), v);
            }
        }
        metadata
            .metrics
            .insert("val_dynamic_map".into(), record.val_dynamic_map);
        save_checkpoint(
            &out_dir.join(stage_dir_name(stage)),
            &model,
            &setup.grid,
            &metadata,
            None,
        )?;
        progress.stages.push(record.clone());
        dogm_core::io::write_json_atomic(&out_dir.join("progress.json"), &progress)
            .map_err(io_err(&out_dir.join("progress.json")))?;
        crate::log::write_plots(&out_dir, &log)?;
        if opts.progress {
            eprintln!(
                "stage {stage:>2} ({segment_s:>4} s): loss {last_loss:.4} | val IoU dyn {} (baseline {}) | dyn mAP {:.3} (baseline {:.3}) | {:.0}+{:.0}+{:.0} s",
                fmt_opt(record.val_iou[2]),
                fmt_opt(record.baseline_iou[2]),
                record.val_dynamic_map,
                record.baseline_dynamic_map,
                gen_s,
                train_s,
                val_s
            );
        }
        prev_model = Some((model, weights));
    }
    Ok(RunSummary { out_dir, progress })
}

/// The network in the loop, with the prior correction of `[net.loss]` for its class weights.
fn make_corrector(
    setup: &RunSetup,
    model: DogmUNet,
    weights: &ClassWeights,
    device: &burn::prelude::Device,
) -> NetCorrector {
    NetCorrector::new(model, setup.grid, device.clone())
        .with_prior_correction(weights)
        .with_loss_config(&setup.net.loss)
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_owned(), |v| format!("{:.3}", v))
}

fn prepare_run_dir(
    out_dir: &Path,
    setup: &RunSetup,
    opts: &RunOptions,
) -> Result<Progress, TrainError> {
    let exists = out_dir.join("progress.json").exists() || out_dir.join("config.toml").exists();
    let old = std::fs::read_to_string(out_dir.join("config.toml")).unwrap_or_default();
    let same_config = !old.is_empty() && old == setup.file.text;
    // A run directory of the same config is continued (a finished one is left as it is), so the
    // README's main command can be run again; another config's run is never overwritten silently.
    let resume = opts.resume || (exists && same_config && !opts.overwrite);
    if exists && opts.overwrite {
        std::fs::remove_dir_all(out_dir).map_err(io_err(out_dir))?;
    } else if exists && !resume {
        return Err(TrainError::RunDir {
            path: out_dir.to_path_buf(),
            message: "already holds a run of another config; pass --overwrite to start over (or another [train] out_dir)"
                .into(),
        });
    }
    std::fs::create_dir_all(out_dir).map_err(io_err(out_dir))?;
    let progress = if resume {
        if !old.is_empty() && !same_config {
            return Err(TrainError::RunDir {
                path: out_dir.to_path_buf(),
                message: format!(
                    "was started with a different config than {}; resume with the same config",
                    setup.file.path.display()
                ),
            });
        }
        read_progress(out_dir)?
    } else {
        Progress::default()
    };
    if progress.stages.len() > setup.train.stages_s.len() {
        return Err(TrainError::RunDir {
            path: out_dir.to_path_buf(),
            message: "has more completed stages than the config lists".into(),
        });
    }
    setup.file.write_copy(out_dir)?;
    Ok(progress)
}
