//! The radar-centric DOGM filter (Ronecker et al.; spec `dogm.md` §§2–10).
//!
//! - [`config`]: the `[dogm]` config section and its validated form;
//! - [`ism`]: the radar inverse sensor model and the [`MeasurementGrid`] (with `d_meas`);
//! - [`bayes`]: transition matrix `T(Δt) = expm(QΔt)`, 4-state update, clamping;
//! - [`particles`]: the particle filter in dynamic cells (SoA [`Particles`]);
//! - [`objects`]: HDBSCAN objects from particles;
//! - [`fusion`]: paper Table I as pure functions, and the write-back;
//! - [`history`]: the last K maps aligned into the current ego view (the corrector's stack);
//! - [`view`]: integer ego-motion shift and nearest resampling between grid frames;
//! - [`engine`]: [`Dogm`], which runs a whole cycle.

pub mod bayes;
pub mod config;
pub mod engine;
pub mod fusion;
pub mod history;
pub mod ism;
pub mod objects;
mod par;
pub mod particles;
mod round;
pub mod view;

pub use config::{DogmConfig, DogmParams};
pub use engine::{Dogm, StageTimings};
pub use fusion::{fuse_cell, fuse_grid};
pub use history::History;
pub use ism::MeasurementGrid;
pub use objects::DetectedObject;
pub use particles::{ParticleStats, Particles};
