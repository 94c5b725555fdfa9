//! What one DOGM cycle consumes: radar detections already placed in the world frame.
//!
//! The dataset module ([`crate::dataset`]) turns nuScenes sweeps into [`CycleInput`]s (all I/O
//! and frame chains happen there); the filter ([`crate::filter::Dogm::step`]) is pure and only
//! reads these values. World = the nuScenes global frame (m), flattened to the ground plane.

use serde::{Deserialize, Serialize};

use crate::grid::EgoPose2;

/// Radar channel index, in the nuScenes order used everywhere in this workspace.
pub const RADAR_CHANNELS: [&str; 5] = [
    "RADAR_FRONT",
    "RADAR_FRONT_LEFT",
    "RADAR_FRONT_RIGHT",
    "RADAR_BACK_LEFT",
    "RADAR_BACK_RIGHT",
];

/// Pose of one radar at the time of its sweep, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RadarView {
    /// Index into [`RADAR_CHANNELS`].
    pub radar: u8,
    /// World position of the sensor (m).
    pub sensor_world_m: [f64; 2],
    /// Boresight heading in the world frame (rad).
    pub yaw_world_rad: f64,
    /// Timestamp of the sweep (µs).
    pub timestamp_us: i64,
}

/// One radar detection, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// World position of the detection (m).
    pub pos_world_m: [f64; 2],
    /// Index into [`CycleInput::radars`] of the radar that saw it.
    pub view: u16,
    /// Ego-motion-compensated range rate (m/s, > 0 receding), from (vx_comp, vy_comp).
    pub range_rate_mps: f32,
    /// Radar cross-section (dBsm).
    pub rcs_dbsm: f32,
    /// Whether the Doppler of this detection is trustworthy (ambig_state 3 on real data).
    pub doppler_valid: bool,
}

/// Everything one DOGM cycle needs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CycleInput {
    /// Cycle time (µs): the reference sweep's timestamp.
    pub timestamp_us: i64,
    /// Flat (yaw-only) ego pose at the cycle time, in the world frame.
    pub ego: EgoPose2,
    /// The radars contributing to this cycle (latest sweep of each, within the age limit).
    pub radars: Vec<RadarView>,
    /// All detections of those sweeps, after the configured point filter.
    pub detections: Vec<Detection>,
    /// Token of the reference sample_data (empty for hand-made inputs).
    pub sample_data_token: String,
    /// Token of the keyframe sample when the reference sweep is a keyframe.
    pub keyframe_sample_token: Option<String>,
}
