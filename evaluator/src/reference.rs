//! The paper's published numbers (Ronecker et al. 2024, Tables II–IV, nuScenes val, percent),
//! as restated in `spec/paper.md` and `spec/dogm.md` §11. Printed beside our results as reference
//! rows; they were measured on real nuScenes, not on the synthetic dataset.

/// One reference row: a label and values in the table's column order (`None` = not reported).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefRow {
    /// Method as the paper names it.
    pub method: &'static str,
    /// Values in percent.
    pub values: &'static [Option<f64>],
}

macro_rules! row {
    ($m:expr, [$($v:expr),*]) => { RefRow { method: $m, values: &[$(Some($v)),*] } };
}

/// Table II, IoU: free, static, dynamic, mIoU.
pub const TABLE2_IOU: [RefRow; 2] = [
    row!("Radar-Centric [5]", [98.0, 73.9, 17.4, 63.1]),
    row!("Ours (hybrid)", [97.7, 71.8, 20.1, 63.2]),
];
/// Table II, recall: free, static, dynamic, mean.
pub const TABLE2_RECALL: [RefRow; 2] = [
    row!("Radar-Centric [5]", [100.0, 74.2, 17.4, 63.9]),
    row!("Ours (hybrid)", [100.0, 72.0, 20.4, 64.1]),
];
/// Table II, precision: free, static, dynamic, mean.
pub const TABLE2_PRECISION: [RefRow; 2] = [
    row!("Radar-Centric [5]", [98.1, 99.1, 81.6, 92.9]),
    row!("Ours (hybrid)", [97.7, 99.6, 88.0, 95.1]),
];
/// Table III, AP: car, truck, bicycle, motorcycle, adult, mAP.
pub const TABLE3_AP: [RefRow; 2] = [
    row!("Radar-Centric [5]", [19.3, 14.2, 1.2, 13.6, 0.1, 9.7]),
    row!("Ours (hybrid)", [27.1, 18.4, 8.9, 28.6, 4.9, 17.6]),
];
/// Table III, recall: car, truck, bicycle, motorcycle, adult, mean.
pub const TABLE3_RECALL: [RefRow; 2] = [
    row!("Radar-Centric [5]", [25.4, 19.2, 1.6, 18.4, 0.24, 12.9]),
    row!("Ours (hybrid)", [35.3, 24.8, 12.0, 37.0, 10.4, 23.9]),
];
/// Table III, precision: car, truck, bicycle, motorcycle, adult, mean.
pub const TABLE3_PRECISION: [RefRow; 2] = [
    row!("Radar-Centric [5]", [13.1, 4.1, 0.7, 5.1, 0.2, 4.6]),
    row!("Ours (hybrid)", [13.9, 3.9, 1.2, 6.5, 3.0, 5.7]),
];
/// Table IV: AP4.0 car, AP car (cars at any speed).
pub const TABLE4: [RefRow; 5] = [
    row!("PointPillars [32], [34]", [38.70, 22.44]),
    row!("KPPillars [33]", [41.47, 24.37]),
    row!("KPBEV [34]", [42.27, 25.26]),
    row!("KPPillarsBEV [34]", [43.68, 26.42]),
    row!("Ours (hybrid DOGM)", [33.00, 16.36]),
];

/// The Table III class names the reference rows refer to, in column order.
pub const TABLE3_CLASSES: [&str; 5] = ["car", "truck", "bicycle", "motorcycle", "adult"];
