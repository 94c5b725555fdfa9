//! The 13 nuScenes JSON tables as serde structs, with the exact field names and types of the
//! official files (`<dataroot>/<version>/<table>.json`, one JSON array of records per table).
//!
//! Conventions (nuScenes schema):
//! - every record has a unique `token`; foreign keys are tokens; an empty linked-list pointer
//!   (`prev`/`next`) is the empty string `""`;
//! - quaternions are scalar-first `[w, x, y, z]`; translations are metres; timestamps are
//!   integer microseconds;
//! - `sample_annotation.size` is `[w, l, h]` (width, length, height) in metres.
//!
//! Serialising these structs with `serde_json` yields files the official `nuscenes-devkit`
//! loads. Floating-point vectors deserialise a JSON `null` as NaN (and `serde_json` writes NaN as
//! `null`), so that a NaN written by another tool reaches the loader's quaternion/translation
//! validation and is reported with its table and token instead of failing as a bare parse error.

use serde::{Deserialize, Deserializer, Serialize};

/// Deserialises `[f64; N]` where a JSON `null` element becomes NaN.
fn nullable_f64_array<'de, D, const N: usize>(d: D) -> Result<[f64; N], D::Error>
where
    D: Deserializer<'de>,
    [Option<f64>; N]: Deserialize<'de>,
{
    let values = <[Option<f64>; N]>::deserialize(d)?;
    Ok(values.map(|v| v.unwrap_or(f64::NAN)))
}

/// `category.json`: taxonomy of object categories (e.g. `vehicle.car`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Category {
    /// Unique record identifier.
    pub token: String,
    /// Category name, e.g. `vehicle.car`, `human.pedestrian.adult`.
    pub name: String,
    /// Free-text description.
    pub description: String,
    /// lidarseg class index (present in newer releases only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index: Option<u32>,
}

/// `attribute.json`: properties of an instance that can change (e.g. `vehicle.moving`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attribute {
    /// Unique record identifier.
    pub token: String,
    /// Attribute name, e.g. `vehicle.parked`.
    pub name: String,
    /// Free-text description.
    pub description: String,
}

/// `visibility.json`: visibility bins (tokens are `"1"`…`"4"` in real data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Visibility {
    /// Unique record identifier.
    pub token: String,
    /// Visibility level, e.g. `v0-40`.
    pub level: String,
    /// Free-text description.
    pub description: String,
}

/// `instance.json`: one object instance, annotated over several samples of one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Instance {
    /// Unique record identifier.
    pub token: String,
    /// Foreign key → [`Category`].
    pub category_token: String,
    /// Number of annotations of this instance.
    pub nbr_annotations: u32,
    /// Foreign key → first [`SampleAnnotation`] of this instance.
    pub first_annotation_token: String,
    /// Foreign key → last [`SampleAnnotation`] of this instance.
    pub last_annotation_token: String,
}

/// `sensor.json`: a sensor type (one per channel).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sensor {
    /// Unique record identifier.
    pub token: String,
    /// Channel name, e.g. `RADAR_FRONT`, `LIDAR_TOP`, `CAM_FRONT`.
    pub channel: String,
    /// `camera`, `lidar` or `radar`.
    pub modality: String,
}

/// `calibrated_sensor.json`: sensor → ego extrinsics (and camera intrinsics).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibratedSensor {
    /// Unique record identifier.
    pub token: String,
    /// Foreign key → [`Sensor`].
    pub sensor_token: String,
    /// Sensor origin in the ego frame `[x, y, z]` (m).
    #[serde(deserialize_with = "nullable_f64_array")]
    pub translation: [f64; 3],
    /// Sensor orientation in the ego frame, `[w, x, y, z]`.
    #[serde(deserialize_with = "nullable_f64_array")]
    pub rotation: [f64; 4],
    /// 3×3 camera matrix for cameras; `[]` for lidar and radar.
    pub camera_intrinsic: Vec<Vec<f64>>,
}

/// `ego_pose.json`: ego → global pose at one sample_data timestamp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EgoPose {
    /// Unique record identifier.
    pub token: String,
    /// Timestamp (µs).
    pub timestamp: i64,
    /// Ego orientation in the global frame, `[w, x, y, z]`.
    #[serde(deserialize_with = "nullable_f64_array")]
    pub rotation: [f64; 4],
    /// Ego origin (rear-axle midpoint) in the global frame `[x, y, z]` (m); z is 0 in real data.
    #[serde(deserialize_with = "nullable_f64_array")]
    pub translation: [f64; 3],
}

/// `log.json`: one recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Log {
    /// Unique record identifier.
    pub token: String,
    /// Log file name, e.g. `n015-2018-07-24-11-22-45+0800`.
    pub logfile: String,
    /// Vehicle name.
    pub vehicle: String,
    /// Date `YYYY-MM-DD`.
    pub date_captured: String,
    /// Map location, e.g. `singapore-onenorth`.
    pub location: String,
}

/// `scene.json`: a ~20 s sequence of one log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Unique record identifier.
    pub token: String,
    /// Foreign key → [`Log`].
    pub log_token: String,
    /// Number of samples (keyframes).
    pub nbr_samples: u32,
    /// Foreign key → first [`Sample`].
    pub first_sample_token: String,
    /// Foreign key → last [`Sample`].
    pub last_sample_token: String,
    /// Scene name, e.g. `scene-0061` (or `synth-0000` in synthetic versions).
    pub name: String,
    /// Free-text description.
    pub description: String,
}

/// `sample.json`: an annotated keyframe (2 Hz).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Unique record identifier.
    pub token: String,
    /// Timestamp (µs).
    pub timestamp: i64,
    /// Foreign key → previous [`Sample`] of the scene, `""` at the start.
    pub prev: String,
    /// Foreign key → next [`Sample`] of the scene, `""` at the end.
    pub next: String,
    /// Foreign key → [`Scene`].
    pub scene_token: String,
}

/// `sample_data.json`: one sensor recording (a radar sweep, lidar sweep or image).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleData {
    /// Unique record identifier.
    pub token: String,
    /// Foreign key → [`Sample`]: the keyframe itself, or for non-keyframes the sample that
    /// **follows** this recording in time.
    pub sample_token: String,
    /// Foreign key → [`EgoPose`] at this recording's timestamp.
    pub ego_pose_token: String,
    /// Foreign key → [`CalibratedSensor`].
    pub calibrated_sensor_token: String,
    /// Timestamp (µs).
    pub timestamp: i64,
    /// File format: `pcd`, `jpg`, …
    pub fileformat: String,
    /// Whether this recording is a keyframe of its sample.
    pub is_key_frame: bool,
    /// Image height in pixels (0 for non-images).
    pub height: u32,
    /// Image width in pixels (0 for non-images).
    pub width: u32,
    /// Path relative to the dataroot, e.g. `samples/RADAR_FRONT/…__RADAR_FRONT__<µs>.pcd`.
    pub filename: String,
    /// Foreign key → previous [`SampleData`] of the same sensor, `""` at the start.
    pub prev: String,
    /// Foreign key → next [`SampleData`] of the same sensor, `""` at the end.
    pub next: String,
}

/// `sample_annotation.json`: one 3-D box of one instance at one sample, global frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleAnnotation {
    /// Unique record identifier.
    pub token: String,
    /// Foreign key → [`Sample`] (a sample, not a sample_data).
    pub sample_token: String,
    /// Foreign key → [`Instance`].
    pub instance_token: String,
    /// Foreign key → [`Visibility`].
    pub visibility_token: String,
    /// Foreign keys → [`Attribute`].
    pub attribute_tokens: Vec<String>,
    /// Box centre in the global frame `[x, y, z]` (m).
    #[serde(deserialize_with = "nullable_f64_array")]
    pub translation: [f64; 3],
    /// Box size `[w, l, h]` (m): width, length (along the heading), height.
    #[serde(deserialize_with = "nullable_f64_array")]
    pub size: [f64; 3],
    /// Box orientation in the global frame, `[w, x, y, z]`.
    #[serde(deserialize_with = "nullable_f64_array")]
    pub rotation: [f64; 4],
    /// Foreign key → previous annotation of the same instance, `""` at the start.
    pub prev: String,
    /// Foreign key → next annotation of the same instance, `""` at the end.
    pub next: String,
    /// Number of lidar points in the box.
    pub num_lidar_pts: u32,
    /// Number of radar points in the box (all radars, unfiltered).
    pub num_radar_pts: u32,
}

/// `map.json`: a map layer shared by several logs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Map {
    /// Unique record identifier.
    pub token: String,
    /// Foreign keys → [`Log`]s that use this map.
    pub log_tokens: Vec<String>,
    /// Map category, `semantic_prior` in real data.
    pub category: String,
    /// Map file path relative to the dataroot, e.g. `maps/<hash>.png`.
    pub filename: String,
}

/// Table names in the devkit's load order (file stem of `<table>.json`).
pub const TABLE_NAMES: [&str; 13] = [
    "category",
    "attribute",
    "visibility",
    "instance",
    "sensor",
    "calibrated_sensor",
    "ego_pose",
    "log",
    "scene",
    "sample",
    "sample_data",
    "sample_annotation",
    "map",
];

/// A record type with a token (every table).
pub trait Record {
    /// Table name (file stem).
    const TABLE: &'static str;
    /// The record's unique token.
    fn token(&self) -> &str;
}

macro_rules! impl_record {
    ($($ty:ty => $name:literal),* $(,)?) => {
        $(impl Record for $ty {
            const TABLE: &'static str = $name;
            fn token(&self) -> &str {
                &self.token
            }
        })*
    };
}

impl_record!(
    Category => "category",
    Attribute => "attribute",
    Visibility => "visibility",
    Instance => "instance",
    Sensor => "sensor",
    CalibratedSensor => "calibrated_sensor",
    EgoPose => "ego_pose",
    Log => "log",
    Scene => "scene",
    Sample => "sample",
    SampleData => "sample_data",
    SampleAnnotation => "sample_annotation",
    Map => "map",
);

#[cfg(test)]
mod tests {
    use super::*;

    /// A visibility record in the layout of the real `visibility.json`.
    #[test]
    fn visibility_real_layout() -> Result<(), serde_json::Error> {
        let v: Visibility = serde_json::from_str(
            r#"{"description": "visibility of whole object is between 0 and 40%", "token": "1", "level": "v0-40"}"#,
        )?;
        assert_eq!(v.level, "v0-40");
        assert_eq!(v.token, "1");
        Ok(())
    }

    #[test]
    fn category_index_optional_and_omitted() -> Result<(), serde_json::Error> {
        let c: Category =
            serde_json::from_str(r#"{"token": "t", "name": "vehicle.car", "description": "d"}"#)?;
        assert_eq!(c.index, None);
        assert!(!serde_json::to_string(&c)?.contains("index"));
        let c: Category = serde_json::from_str(
            r#"{"token": "t", "name": "vehicle.car", "description": "d", "index": 17}"#,
        )?;
        assert_eq!(c.index, Some(17));
        Ok(())
    }

    #[test]
    fn radar_calibration_empty_intrinsic_and_null_is_nan() -> Result<(), serde_json::Error> {
        let cs: CalibratedSensor = serde_json::from_str(
            r#"{"token": "c", "sensor_token": "s", "translation": [3.412, 0.0, 0.5],
                "rotation": [null, 0.0, 0.0, 0.0], "camera_intrinsic": []}"#,
        )?;
        assert!(cs.camera_intrinsic.is_empty());
        assert!(cs.rotation[0].is_nan());
        // serde_json writes NaN back as null, so the round trip is stable.
        let text = serde_json::to_string(&cs)?;
        assert!(text.contains("[null,0.0,0.0,0.0]"), "{text}");
        Ok(())
    }

    #[test]
    fn missing_field_is_an_error() {
        let r: Result<Sample, _> =
            serde_json::from_str(r#"{"token": "a", "timestamp": 1, "prev": "", "next": ""}"#);
        let msg = r.err().map(|e| e.to_string()).unwrap_or_default();
        assert!(msg.contains("scene_token"), "{msg}");
    }
}
