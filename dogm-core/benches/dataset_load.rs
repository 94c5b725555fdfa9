//! Table load time of a synthetic dataset with 100 scenes (`NuScenes::load`: parse the 13 JSON
//! tables, index tokens, resolve foreign keys). Reports the time per load and, as throughput,
//! MB of JSON per second.
//!
//! The dataset is not generated here (that takes minutes); make it once with
//!
//! ```text
//! dogm synth --out data/synth100 --scenes 100 --name synth100
//! ```
//!
//! and point `DOGM_BENCH_DATAROOT` at it (version `DOGM_BENCH_VERSION`, default
//! `v1.0-synthetic-synth100`). Without it the bench prints a message and measures nothing.
//!
//! Run: `DOGM_BENCH_DATAROOT=data/synth100 cargo bench -p dogm-core --bench dataset_load`.

use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use dogm_core::dataset::NuScenes;
use dogm_core::dataset::schema::TABLE_NAMES;

fn bench_load(c: &mut Criterion) {
    let Some(root) = std::env::var_os("DOGM_BENCH_DATAROOT").map(PathBuf::from) else {
        eprintln!("dataset_load: DOGM_BENCH_DATAROOT is not set; skipping (see the bench's doc)");
        return;
    };
    let version = std::env::var("DOGM_BENCH_VERSION")
        .unwrap_or_else(|_| "v1.0-synthetic-synth100".to_owned());
    let dir = root.join(&version);
    let json_bytes: u64 = TABLE_NAMES
        .iter()
        .filter_map(|t| std::fs::metadata(dir.join(format!("{t}.json"))).ok())
        .map(|m| m.len())
        .sum();
    let db = match NuScenes::load(&root, &version) {
        Ok(db) => db,
        Err(e) => {
            eprintln!(
                "dataset_load: cannot load {version} from {}: {e}; skipping",
                root.display()
            );
            return;
        }
    };
    eprintln!(
        "dataset_load: {version}: {} scenes, {} sample_data, {} annotations, {:.1} MB of JSON",
        db.scene().len(),
        db.sample_data().len(),
        db.sample_annotation().len(),
        json_bytes as f64 / 1e6
    );
    drop(db);
    let mut g = c.benchmark_group("table_load");
    g.sample_size(10);
    g.throughput(Throughput::Bytes(json_bytes));
    g.bench_function(version.as_str(), |b| {
        b.iter(|| NuScenes::load(&root, &version).map(|db| db.sample_data().len()))
    });
    g.finish();
}

criterion_group!(benches, bench_load);
criterion_main!(benches);
