//! Result sets, their Markdown tables in the paper's layout, and the output files.
//!
//! - `results.md`: Tables II, III, IV in the paper's layout, one row per evaluated method
//!   ("this run: baseline", "this run: hybrid") under the paper's own rows, which are labelled
//!   "paper:" and were measured on real nuScenes val; then per-class detail and the policies.
//! - `results.json`: every number, the policies, and the config used (text and parsed sections).
//! - `detections.json`: predictions in the nuScenes detection submission format (global frame,
//!   sample tokens, `detection_score`; see [`submission_json`]) for the primary method (hybrid if
//!   evaluated, else baseline); with a hybrid, the baseline's go to `detections_baseline.json`.
//!
//! Every file is written atomically ([`dogm_core::io::write_atomic`]).

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use dogm_core::grid::GridSpec;
use labeler::{LabelStats, LabelerConfig};
use serde::Serialize;
use serde_json::json;

use crate::class_prior::SpeedClassPrior;
use crate::config::{EvalConfig, PredictionClasses};
use crate::detection::{ClassAp, DetectionResults, SampleDetections};
use crate::error::EvalError;
use crate::grid_metrics::{ConfusionMatrix, GridMetrics, StateScores};
use crate::reference::{self, RefRow};

/// Everything measured for one method.
#[derive(Debug, Clone, Serialize)]
pub struct MethodResults {
    /// `baseline` or `hybrid`.
    pub method: String,
    /// Table II.
    pub grid: GridMetrics,
    /// The pooled confusion matrix behind Table II.
    pub confusion: ConfusionMatrix,
    /// Tables III and IV.
    pub detection: DetectionResults,
    /// Per-keyframe GT and predictions (written to the submission file, not to results.json).
    #[serde(skip)]
    pub samples: Vec<SampleDetections>,
}

/// A full evaluation: one or two methods on the same scenes and ground truth.
#[derive(Debug, Clone, Serialize)]
pub struct Results {
    /// Baseline first, then the hybrid if it was evaluated.
    pub methods: Vec<MethodResults>,
    /// Scenes evaluated.
    pub scenes: Vec<String>,
    /// Keyframes evaluated.
    pub keyframes: usize,
    /// Grid geometry (also the detection square).
    pub grid: GridSpec,
    /// The `[eval]` section used.
    pub eval_config: EvalConfig,
    /// The `[labeler]` section used for the ground truth.
    pub labeler_config: LabelerConfig,
    /// Summed labeler counts over all keyframes.
    pub label_stats: LabelStats,
    /// The choices behind the numbers, in words (also printed under the tables).
    pub notes: Vec<String>,
    /// The config file text the run used.
    pub config_text: String,
    /// Where the data came from (dataroot, version, split).
    pub dataset: String,
    /// The fitted class prior of `prediction_classes = "speed_prior"` (`None` otherwise).
    pub class_prior: Option<SpeedClassPrior>,
}

/// The policy notes for a run (see [`Results::notes`]).
pub fn policy_notes(
    grid: &GridSpec,
    eval: &EvalConfig,
    lab: &LabelerConfig,
    prior: Option<&SpeedClassPrior>,
) -> Vec<String> {
    let pred = match eval.prediction_classes {
        PredictionClasses::EveryClass => {
            "class-agnostic predictions: every prediction is a candidate for every class (eval.prediction_classes = \"every_class\")".to_owned()
        }
        PredictionClasses::Labelled => {
            "predictions with a class count for that class only, unlabelled ones for every class (eval.prediction_classes = \"labelled\")".to_owned()
        }
        PredictionClasses::SpeedPrior => format!(
            "class-agnostic predictions, each a candidate for every class with score confidence × p(class | speed), a Gaussian naive Bayes over ln(speed) fitted on another split (eval.prediction_classes = \"speed_prior\"; beyond the paper){}",
            prior.map_or(String::new(), |p| format!(
                "; class prior p(class | speed), fitted on the dynamic annotations of split {:?}: {}",
                p.split,
                p.describe()
            ))
        ),
    };
    vec![
        format!(
            "ground truth: the baseline DOGMap corrected with boxes of categories {:?}; box speed < {} m/s → static, else dynamic; NaN box velocity → {} (labeler.nan_velocity); dynamic cells outside boxes: {} (labeler.dynamic_outside_boxes)",
            lab.categories,
            lab.dynamic_speed_mps,
            config_name(&lab.nan_velocity),
            config_name(&lab.dynamic_outside_boxes)
        ),
        "Table II counts observed cells only: cells whose ground truth is not unknown; counts are pooled over all keyframes; a predicted unknown on an observed cell is a miss".to_owned(),
        format!(
            "Table III: GT objects with speed > {} m/s whose centre lies in the {} m × {} m grid around the ego; NaN GT velocity → {} (eval.nan_velocity)",
            eval.dynamic_speed_mps,
            grid.extent_m,
            grid.extent_m,
            config_name(&eval.nan_velocity)
        ),
        pred,
        format!(
            "AP: nuScenes devkit accumulate/calc_ap, centre distance < {:?} m, min_recall {}, min_precision {}; class AP = mean over thresholds; mAP = mean over classes",
            eval.dist_ths_m, eval.min_recall, eval.min_precision
        ),
        format!(
            "recall R = TP/#GT and precision P = TP/(TP+FP) at {} m over all predictions (no score cut); the Recall / Prec. columns are means over the classes",
            eval.recall_precision_dist_m
        ),
        format!(
            "devkit filters: GT without lidar+radar points dropped = {}; bicycle-rack filter = {}; devkit class_range not applied (the square grid replaces it)",
            eval.drop_gt_without_points, eval.bike_rack_filter
        ),
        format!(
            "Table IV: class {:?} at any speed, AP over {:?} m and AP4.0 at 4 m",
            eval.table4_class, eval.dist_ths_m
        ),
        "rows marked \"paper:\" are the paper's published numbers on real nuScenes val (Ronecker et al. 2024), not measured here".to_owned(),
    ]
}

/// Notes that depend on the evaluated scenes (appended to [`Results::notes`]): the Table III
/// classes without any GT object, and those whose AP is 0 for every method. Both still enter
/// the mAP with 0, as in the devkit, so on a small split the mAP is the mean AP of the few
/// remaining classes scaled by their share — which the notes say, with the names.
pub fn data_notes(methods: &[MethodResults], eval: &EvalConfig) -> Vec<String> {
    let Some(first) = methods.first() else {
        return Vec::new();
    };
    let classes = &first.detection.classes;
    let mut no_gt = Vec::new();
    let mut zero = Vec::new();
    let mut live = Vec::new();
    for c in classes {
        // Matched by name: a method without the row does not make the class "zero everywhere".
        let zero_everywhere = methods.iter().all(|m| {
            m.detection
                .classes
                .iter()
                .any(|k| k.name == c.name && k.ap == 0.0)
        });
        if c.n_gt == 0 {
            no_gt.push(c.name.clone());
        } else if zero_everywhere {
            zero.push(format!("{} ({} GT)", c.name, c.n_gt));
        } else {
            live.push(c.name.clone());
        }
    }
    let mut notes = Vec::new();
    if !no_gt.is_empty() {
        notes.push(format!(
            "no GT object of class {} in these scenes: AP 0 for every method, counted in the mAP as the devkit does",
            no_gt.join(", ")
        ));
    }
    if !zero.is_empty() {
        let why = match eval.prediction_classes {
            PredictionClasses::EveryClass => {
                "; with class-agnostic predictions every prediction that lands on another class's object is a false positive for this one"
            }
            PredictionClasses::Labelled => "",
            PredictionClasses::SpeedPrior => {
                "; every prediction is a candidate for this class too, ranked by confidence × p(class | speed)"
            }
        };
        notes.push(format!(
            "AP 0 for every method although GT exists: {} — at every threshold, precision stays at or below min_precision {} wherever recall exceeds min_recall {} (or recall never does){why}",
            zero.join(", "),
            eval.min_precision,
            eval.min_recall
        ));
    }
    if (!no_gt.is_empty() || !zero.is_empty()) && !live.is_empty() {
        notes.push(format!(
            "so the mAP here is {}/{} of the mean AP of {}",
            live.len(),
            classes.len(),
            live.join(", ")
        ));
    }
    notes
}

fn pct(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{:.*}", digits, 100.0 * x),
        _ => "—".to_owned(),
    }
}

/// A published value with at least `digits` decimals, more where the paper printed more
/// (Table III's 0.24).
fn ref_cell(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) => {
            let scale = 10f64.powi(digits as i32);
            let d = if ((x * scale).round() - x * scale).abs() < 1e-6 {
                digits
            } else {
                digits + 1
            };
            format!("{x:.d$}")
        }
        None => "—".to_owned(),
    }
}

/// The config spelling of an enum value (its serde name), for the notes.
fn config_name<T: Serialize + std::fmt::Debug>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(serde_json::Value::String(s)) => s,
        _ => format!("{v:?}"),
    }
}

fn table(
    out: &mut String,
    header: &[String],
    refs: &[RefRow],
    ours: &[(String, Vec<String>)],
    ref_digits: usize,
) {
    let _ = writeln!(out, "| {} |", header.join(" | "));
    let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
    for r in refs {
        let cells: Vec<String> = r.values.iter().map(|v| ref_cell(*v, ref_digits)).collect();
        let _ = writeln!(out, "| paper: {} | {} |", r.method, cells.join(" | "));
    }
    for (name, cells) in ours {
        let _ = writeln!(out, "| **this run: {}** | {} |", name, cells.join(" | "));
    }
    let _ = writeln!(out);
}

fn grid_cells(s: &StateScores) -> Vec<String> {
    s.columns().iter().map(|v| pct(*v, 1)).collect()
}

fn class_lookup<'a>(d: &'a DetectionResults, name: &str) -> Option<&'a ClassAp> {
    d.classes.iter().find(|c| c.name == name)
}

/// Renders `results.md`.
pub fn markdown(r: &Results) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# Evaluation results\n");
    let _ = writeln!(
        out,
        "Data: {} — {} scene(s), {} keyframe(s); grid {} m at {} m. Methods: {}.\n",
        r.dataset,
        r.scenes.len(),
        r.keyframes,
        r.grid.extent_m,
        r.grid.resolution_m,
        r.methods
            .iter()
            .map(|m| m.method.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let h = |first: &str, cols: &[&str]| -> Vec<String> {
        std::iter::once(first.to_owned())
            .chain(cols.iter().map(|c| (*c).to_owned()))
            .collect()
    };
    let _ = writeln!(out, "## Table II: grid evaluation (percent)\n");
    for (title, cols, refs, pick) in [
        (
            "IoU",
            ["IoU free", "IoU static", "IoU dynamic", "mIoU"],
            &reference::TABLE2_IOU,
            (|g: &GridMetrics| g.iou) as fn(&GridMetrics) -> StateScores,
        ),
        (
            "Recall",
            ["R free", "R static", "R dynamic", "Recall"],
            &reference::TABLE2_RECALL,
            |g: &GridMetrics| g.recall,
        ),
        (
            "Precision",
            ["P free", "P static", "P dynamic", "Precision"],
            &reference::TABLE2_PRECISION,
            |g: &GridMetrics| g.precision,
        ),
    ] {
        let _ = writeln!(out, "**{title}**\n");
        let ours: Vec<(String, Vec<String>)> = r
            .methods
            .iter()
            .map(|m| (m.method.clone(), grid_cells(&pick(&m.grid))))
            .collect();
        table(&mut out, &h("Method", &cols), refs, &ours, 1);
    }

    let _ = writeln!(out, "## Table III: dynamic object detection (percent)\n");
    let names: Vec<String> = r
        .eval_config
        .classes
        .iter()
        .map(|c| c.name.clone())
        .collect();
    let same_classes = names
        .iter()
        .map(String::as_str)
        .eq(reference::TABLE3_CLASSES);
    for (title, last, refs, pick, mean) in [
        (
            "AP",
            "mAP",
            &reference::TABLE3_AP[..],
            (|c: &ClassAp| Some(c.ap)) as fn(&ClassAp) -> Option<f64>,
            (|d: &DetectionResults| Some(d.map)) as fn(&DetectionResults) -> Option<f64>,
        ),
        (
            "Recall",
            "Recall",
            &reference::TABLE3_RECALL[..],
            |c: &ClassAp| c.recall,
            |d: &DetectionResults| d.mean_recall,
        ),
        (
            "Precision",
            "Prec.",
            &reference::TABLE3_PRECISION[..],
            |c: &ClassAp| c.precision,
            |d: &DetectionResults| d.mean_precision,
        ),
    ] {
        let _ = writeln!(out, "**{title}**\n");
        let mut header = vec!["Method".to_owned()];
        header.extend(names.iter().map(|n| format!("{title} {n}")));
        header.push(last.to_owned());
        header.push(format!("{title} all dynamic (class-agnostic)"));
        let mut refs_ext: Vec<RefRow> = Vec::new();
        if same_classes {
            refs_ext.extend(refs.iter().copied());
        }
        let ours: Vec<(String, Vec<String>)> = r
            .methods
            .iter()
            .map(|m| {
                let d = &m.detection;
                let mut cells: Vec<String> = names
                    .iter()
                    .map(|n| pct(class_lookup(d, n).and_then(pick), 1))
                    .collect();
                cells.push(pct(mean(d), 1));
                cells.push(pct(pick(&d.all_dynamic), 1));
                (m.method.clone(), cells)
            })
            .collect();
        // Reference rows have no class-agnostic column: pad with "—".
        let padded: Vec<(String, Vec<String>)> = refs_ext
            .iter()
            .map(|rr| {
                let mut c: Vec<String> = rr.values.iter().map(|v| ref_cell(*v, 1)).collect();
                c.push("—".to_owned());
                (rr.method.to_owned(), c)
            })
            .collect();
        let _ = writeln!(out, "| {} |", header.join(" | "));
        let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
        for (m, c) in &padded {
            let _ = writeln!(out, "| paper: {} | {} |", m, c.join(" | "));
        }
        table_rows_only(&mut out, &ours);
    }

    let _ = writeln!(
        out,
        "## Table IV: {} detection at any speed\n",
        r.eval_config.table4_class
    );
    let ours: Vec<(String, Vec<String>)> = r
        .methods
        .iter()
        .map(|m| {
            (
                m.method.clone(),
                vec![
                    pct(Some(m.detection.table4_ap4), 2),
                    pct(Some(m.detection.table4.ap), 2),
                ],
            )
        })
        .collect();
    let refs: &[RefRow] = if r.eval_config.table4_class == "car" {
        &reference::TABLE4
    } else {
        &[]
    };
    table(
        &mut out,
        &h(
            "Method",
            &[
                &format!("AP4.0 {}", r.eval_config.table4_class),
                &format!("AP {}", r.eval_config.table4_class),
            ],
        ),
        refs,
        &ours,
        2,
    );

    let _ = writeln!(out, "## Per-class detail (this run)\n");
    for m in &r.methods {
        let _ = writeln!(out, "**{}**\n", m.method);
        let d = &m.detection;
        let mut header = vec!["Row".to_owned()];
        header.extend(r.eval_config.dist_ths_m.iter().map(|t| format!("AP@{t}m")));
        header.extend(["AP", "R", "P", "#GT", "#pred", "TP"].map(str::to_owned));
        let _ = writeln!(out, "| {} |", header.join(" | "));
        let _ = writeln!(out, "|{}", "---|".repeat(header.len()));
        for c in d.classes.iter().chain([&d.all_dynamic, &d.table4]) {
            let mut cells: Vec<String> = c
                .ap_by_threshold
                .iter()
                .map(|t| pct(Some(t.ap), 2))
                .collect();
            cells.extend([
                pct(Some(c.ap), 2),
                pct(c.recall, 2),
                pct(c.precision, 2),
                c.n_gt.to_string(),
                c.n_pred.to_string(),
                c.tp.to_string(),
            ]);
            let _ = writeln!(out, "| {} | {} |", c.name, cells.join(" | "));
        }
        let _ = writeln!(out);
    }

    let _ = writeln!(out, "## How these numbers were computed\n");
    for n in &r.notes {
        let _ = writeln!(out, "- {n}");
    }
    out
}

fn table_rows_only(out: &mut String, ours: &[(String, Vec<String>)]) {
    for (name, cells) in ours {
        let _ = writeln!(out, "| **this run: {}** | {} |", name, cells.join(" | "));
    }
    let _ = writeln!(out);
}

/// nuScenes detection name of a dataset category (devkit `category_to_detection_name`).
pub fn devkit_detection_name(category: &str) -> Option<&'static str> {
    Some(match category {
        "vehicle.car" => "car",
        "vehicle.truck" => "truck",
        "vehicle.bicycle" => "bicycle",
        "vehicle.motorcycle" => "motorcycle",
        "vehicle.bus.bendy" | "vehicle.bus.rigid" => "bus",
        "vehicle.construction" => "construction_vehicle",
        "vehicle.trailer" => "trailer",
        "human.pedestrian.adult"
        | "human.pedestrian.child"
        | "human.pedestrian.construction_worker"
        | "human.pedestrian.police_officer" => "pedestrian",
        "movable_object.barrier" => "barrier",
        "movable_object.trafficcone" => "traffic_cone",
        _ => return None,
    })
}

/// The devkit's limit on boxes per sample.
pub const MAX_BOXES_PER_SAMPLE: usize = 500;

/// Predictions as a nuScenes detection submission: `{"meta": …, "results": {token: [box…]}}`.
///
/// Each prediction is emitted once per devkit detection name of the configured classes (with
/// `every_class`, a class-agnostic centre becomes a candidate of every class there too; with
/// `labelled`, a labelled prediction only under its class's names; with `speed_prior` and its
/// `prior`, under every name with the score `confidence × p(class | speed)`). Translation = `[x, y, 0]`
/// global; the DOGM has no extent or heading, so `size` is a nominal `[1, 1, 1]` m and `rotation`
/// the yaw of the velocity (identity when not moving) — centre-distance AP ignores both.
/// Per sample, the highest-scoring [`MAX_BOXES_PER_SAMPLE`] boxes are kept.
pub fn submission_json(
    samples: &[SampleDetections],
    cfg: &EvalConfig,
    prior: Option<&SpeedClassPrior>,
) -> serde_json::Value {
    let class_names: Vec<(String, Vec<&'static str>)> = cfg
        .classes
        .iter()
        .map(|c| {
            let mut n: Vec<&'static str> = c
                .categories
                .iter()
                .filter_map(|cat| devkit_detection_name(cat))
                .collect();
            n.dedup();
            (c.name.clone(), n)
        })
        .collect();
    let all_names: BTreeSet<&'static str> = class_names
        .iter()
        .flat_map(|(_, n)| n.iter().copied())
        .collect();
    let mut results = serde_json::Map::new();
    for s in samples {
        let mut boxes: Vec<(f64, serde_json::Value)> = Vec::new();
        for p in &s.preds {
            let names: BTreeSet<&'static str> = match (cfg.prediction_classes, &p.class) {
                (PredictionClasses::Labelled, Some(cls)) => class_names
                    .iter()
                    .filter(|(n, _)| n == cls)
                    .flat_map(|(_, v)| v.iter().copied())
                    .collect(),
                _ => all_names.clone(),
            };
            let speed = p.speed_mps();
            let yaw = if speed > 0.0 {
                p.velocity_mps[1].atan2(p.velocity_mps[0])
            } else {
                0.0
            };
            let rotation = [(0.5 * yaw).cos(), 0.0, 0.0, (0.5 * yaw).sin()];
            let posterior = match (cfg.prediction_classes, prior) {
                (PredictionClasses::SpeedPrior, Some(prior)) => Some(prior.posterior(speed)),
                _ => None,
            };
            for name in names {
                // A devkit name's share: the largest of the classes that emit it.
                let score = match &posterior {
                    Some(post) => {
                        p.score
                            * class_names
                                .iter()
                                .zip(post)
                                .filter(|((_, v), _)| v.contains(&name))
                                .map(|(_, &q)| q)
                                .fold(0.0, f64::max)
                    }
                    None => p.score,
                };
                boxes.push((
                    score,
                    json!({
                        "sample_token": s.sample_token,
                        "translation": [p.center_m[0], p.center_m[1], 0.0],
                        "size": [1.0, 1.0, 1.0],
                        "rotation": rotation,
                        "velocity": p.velocity_mps,
                        "detection_name": name,
                        "detection_score": score,
                        "attribute_name": "",
                    }),
                ));
            }
        }
        // Stable sort keeps the original order among equal scores.
        boxes.sort_by(|a, b| b.0.total_cmp(&a.0));
        boxes.truncate(MAX_BOXES_PER_SAMPLE);
        results.insert(
            s.sample_token.clone(),
            serde_json::Value::Array(boxes.into_iter().map(|(_, b)| b).collect()),
        );
    }
    json!({
        "meta": {
            "use_camera": false,
            "use_lidar": false,
            "use_radar": true,
            "use_map": false,
            "use_external": false,
        },
        "results": results,
    })
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> EvalError + '_ {
    move |source| EvalError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `results.md`, `results.json` and the submission file(s) into `dir`; returns the paths.
pub fn write_outputs(r: &Results, dir: &Path) -> Result<Vec<PathBuf>, EvalError> {
    let mut written = Vec::new();
    let md = dir.join("results.md");
    dogm_core::io::write_atomic(&md, markdown(r).as_bytes()).map_err(io_err(&md))?;
    written.push(md);
    let js = dir.join("results.json");
    dogm_core::io::write_json_atomic(&js, r).map_err(io_err(&js))?;
    written.push(js);
    let n = r.methods.len();
    for (i, m) in r.methods.iter().enumerate() {
        let name = if i + 1 == n {
            "detections.json".to_owned()
        } else {
            format!("detections_{}.json", m.method)
        };
        let p = dir.join(name);
        dogm_core::io::write_json_atomic(
            &p,
            &submission_json(&m.samples, &r.eval_config, r.class_prior.as_ref()),
        )
        .map_err(io_err(&p))?;
        written.push(p);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detection::ThresholdAp;

    fn class(name: &str, ap: f64, n_gt: usize) -> ClassAp {
        ClassAp {
            name: name.to_owned(),
            ap,
            ap_by_threshold: vec![ThresholdAp { dist_th_m: 2.0, ap }],
            recall: None,
            precision: None,
            n_gt,
            n_pred: 0,
            tp: 0,
        }
    }

    fn method(aps: &[(&str, f64, usize)]) -> MethodResults {
        let classes: Vec<ClassAp> = aps.iter().map(|&(n, ap, g)| class(n, ap, g)).collect();
        MethodResults {
            method: "m".to_owned(),
            grid: ConfusionMatrix::default().metrics(),
            confusion: ConfusionMatrix::default(),
            detection: DetectionResults {
                classes,
                map: 0.0,
                mean_recall: None,
                mean_precision: None,
                all_dynamic: class("all dynamic", 0.0, 0),
                table4: class("car", 0.0, 0),
                table4_ap4: 0.0,
            },
            samples: Vec::new(),
        }
    }

    #[test]
    fn data_notes_name_the_classes_that_cannot_count() {
        let eval = EvalConfig::default();
        // Baseline: car scores, adult does not; the hybrid lifts bicycle above 0, so bicycle is
        // live; truck has no GT.
        let base = method(&[
            ("car", 0.15, 137),
            ("truck", 0.0, 0),
            ("bicycle", 0.0, 20),
            ("adult", 0.0, 122),
        ]);
        let hyb = method(&[
            ("car", 0.17, 137),
            ("truck", 0.0, 0),
            ("bicycle", 0.01, 20),
            ("adult", 0.0, 122),
        ]);
        let notes = data_notes(&[base, hyb], &eval);
        assert_eq!(notes.len(), 3, "{notes:?}");
        assert!(notes[0].contains("class truck"), "{}", notes[0]);
        assert_note(
            &notes[1],
            &["adult (122 GT)", "false positive for this one"],
            &["bicycle"],
        );
        assert!(
            notes[2].ends_with("2/4 of the mean AP of car, bicycle"),
            "{}",
            notes[2]
        );
    }

    /// `note` contains every one of `has` and none of `lacks`.
    fn assert_note(note: &str, has: &[&str], lacks: &[&str]) {
        for h in has {
            assert!(note.contains(h), "lacks {h:?}: {note}");
        }
        for l in lacks {
            assert!(!note.contains(l), "contains {l:?}: {note}");
        }
    }

    #[test]
    fn data_notes_match_classes_by_name() {
        let eval = EvalConfig::default();
        // The same rows in another order: adult is 0 in both methods, car is not.
        let base = method(&[("car", 0.15, 137), ("adult", 0.0, 122)]);
        let hyb = method(&[("adult", 0.0, 122), ("car", 0.17, 137)]);
        let notes = data_notes(&[base, hyb], &eval);
        assert_eq!(notes.len(), 2, "{notes:?}");
        assert_note(&notes[0], &["adult (122 GT)"], &["car"]);
        assert!(
            notes[1].ends_with("1/2 of the mean AP of car"),
            "{}",
            notes[1]
        );
    }

    #[test]
    fn data_notes_are_empty_when_every_class_counts() {
        let eval = EvalConfig::default();
        let m = method(&[("car", 0.2, 10), ("adult", 0.1, 5)]);
        assert!(data_notes(&[m], &eval).is_empty());
        assert!(data_notes(&[], &eval).is_empty());
    }
}
