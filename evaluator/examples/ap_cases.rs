//! Reads AP test cases (JSON) and prints our APs, for `tools/ap_check.py`, which compares them
//! with the nuScenes devkit's own `accumulate` / `calc_ap`.
//!
//! `cargo run -p evaluator --example ap_cases -- CASES.json` prints `{"ap": [..], "tp": [..], "precision": [[101 values]..]}`.
//! Case format: `{"cases": [{"dist_th": 2.0, "min_recall": 0.1, "min_precision": 0.1,
//! "gt": [[sample, x, y], ...], "preds": [[sample, x, y, score], ...]}]}` where x, y and score
//! are the IEEE-754 bit patterns of the f64 values (as u64), so that no decimal round trip can
//! move a distance across a threshold; the prediction order is the devkit's `EvalBoxes.all` order.

use std::path::PathBuf;

use anyhow::Context;
use evaluator::ap::{GtPoint, PredPoint, accumulate, calc_ap};
use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    dist_th: f64,
    min_recall: f64,
    min_precision: f64,
    gt: Vec<(usize, u64, u64)>,
    preds: Vec<(usize, u64, u64, u64)>,
}

#[derive(Deserialize)]
struct Cases {
    cases: Vec<Case>,
}

fn main() -> anyhow::Result<()> {
    let path: PathBuf = std::env::args_os()
        .nth(1)
        .map(PathBuf::from)
        .context("usage: ap_cases CASES.json")?;
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let cases: Cases =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let mut aps = Vec::with_capacity(cases.cases.len());
    let mut tps = Vec::with_capacity(cases.cases.len());
    let mut curves = Vec::with_capacity(cases.cases.len());
    for c in &cases.cases {
        let f = f64::from_bits;
        let gt: Vec<GtPoint> =
            c.gt.iter()
                .map(|&(sample, x, y)| GtPoint {
                    sample,
                    xy_m: [f(x), f(y)],
                })
                .collect();
        let preds: Vec<PredPoint> = c
            .preds
            .iter()
            .map(|&(sample, x, y, score)| PredPoint {
                sample,
                xy_m: [f(x), f(y)],
                score: f(score),
            })
            .collect();
        let acc = accumulate(&gt, &preds, c.dist_th);
        aps.push(calc_ap(&acc, c.min_recall, c.min_precision));
        tps.push(acc.tp);
        curves.push(acc.precision);
    }
    println!(
        "{}",
        serde_json::json!({ "ap": aps, "tp": tps, "precision": curves })
    );
    Ok(())
}
