//! Scene iteration: radar sweeps, keyframe annotations, box velocities, interpolated boxes and
//! bird's-eye-view footprints, following the devkit's definitions exactly.
//!
//! - [`scene_radar_sweeps`]: every radar sample_data of the five radars of a scene, in
//!   timestamp order, each with its own calibrated sensor (`ego_from_sensor`) and its own ego pose
//!   (`global_from_ego`). The per-channel chains are followed through `prev`/`next` from the
//!   keyframe of the scene's first sample, staying inside the scene.
//! - [`box_velocity`]: the devkit's `box_velocity` (spec §4): centred difference over
//!   `prev`/`next` annotations with **sample** timestamps, one-sided at the ends, NaN for a lone
//!   annotation or when Δt exceeds 1.5 s (3.0 s for the centred difference). Global frame, 3-D.
//! - [`boxes_at`]: the devkit's `get_boxes` (spec §4): at a keyframe, or when the sample has no
//!   previous sample, the sample's own boxes; otherwise each current box whose instance exists
//!   in the previous sample gets its centre linearly interpolated and its rotation slerped
//!   (pyquaternion semantics) at `t = clamp(t_sd, t_prev, t_cur)`, size from the current box;
//!   instances only in the previous sample are dropped.
//! - [`BevBox`]: a box footprint in the flat ego frame: length = `size[1]` along the heading,
//!   width = `size[0]` across (sizes are `[w, l, h]`).

use std::path::PathBuf;

use nalgebra::{Isometry3, UnitQuaternion};
use serde::Serialize;

use super::db::NuScenes;
use super::geometry::{slerp_devkit, wrap_angle_rad, yaw_rad};
use crate::error::DatasetError;
use crate::grid::EgoPose2;
use crate::input::RADAR_CHANNELS;

/// The devkit's default `max_time_diff` of `box_velocity` (s).
pub const BOX_VELOCITY_MAX_TIME_DIFF_S: f64 = 1.5;

/// One radar sweep (a radar sample_data) with its poses.
#[derive(Debug, Clone, PartialEq)]
pub struct RadarSweep {
    /// sample_data token.
    pub token: String,
    /// sample_data index in [`NuScenes::sample_data`].
    pub sample_data_index: usize,
    /// Index into [`RADAR_CHANNELS`].
    pub radar: u8,
    /// Timestamp (µs).
    pub timestamp_us: i64,
    /// Whether this sweep is a keyframe of its sample.
    pub is_key_frame: bool,
    /// Token of the sample (for non-keyframes: the sample that follows in time).
    pub sample_token: String,
    /// Absolute path of the `.pcd` file.
    pub path: PathBuf,
    /// Sensor → ego, from this sweep's calibrated_sensor.
    pub ego_from_sensor: Isometry3<f64>,
    /// Ego → global, from this sweep's own ego_pose.
    pub global_from_ego: Isometry3<f64>,
}

impl RadarSweep {
    /// Channel name, e.g. `RADAR_FRONT`.
    pub fn channel(&self) -> &'static str {
        RADAR_CHANNELS[usize::from(self.radar)]
    }

    /// Sensor → global.
    pub fn global_from_sensor(&self) -> Isometry3<f64> {
        self.global_from_ego * self.ego_from_sensor
    }
}

/// Index into [`RADAR_CHANNELS`] of a channel name.
pub fn radar_index(channel: &str) -> Option<u8> {
    RADAR_CHANNELS
        .iter()
        .position(|c| *c == channel)
        .and_then(|i| u8::try_from(i).ok())
}

/// Sample_data indices of one sensor chain inside scene `scene`, in chain order, starting from
/// the keyframe `start` (prev until the scene's start, then next until its end).
fn chain_in_scene(db: &NuScenes, scene: usize, start: usize) -> Result<Vec<usize>, DatasetError> {
    let in_scene = |sd: usize| db.sample_links(db.sample_data_links(sd).sample).scene == scene;
    let limit = db.sample_data().len();
    let loop_error = |sd: usize| DatasetError::Inconsistent {
        table: "sample_data",
        token: db.sample_data()[sd].token.clone(),
        message: "prev/next chain loops".to_owned(),
    };
    let mut first = start;
    let mut steps = 0usize;
    while let Some(p) = db.sample_data_links(first).prev {
        if !in_scene(p) {
            break;
        }
        first = p;
        steps += 1;
        if steps > limit {
            return Err(loop_error(start));
        }
    }
    let mut out = vec![first];
    let mut cur = first;
    while let Some(n) = db.sample_data_links(cur).next {
        if !in_scene(n) {
            break;
        }
        out.push(n);
        cur = n;
        if out.len() > limit {
            return Err(loop_error(start));
        }
    }
    Ok(out)
}

/// Every radar sweep of the five radars of a scene, sorted by (timestamp, radar index).
///
/// A radar channel without a keyframe in the scene's first sample contributes no sweeps.
pub fn scene_radar_sweeps(
    db: &NuScenes,
    scene_name: &str,
) -> Result<Vec<RadarSweep>, DatasetError> {
    let scene = db.scene_index(scene_name)?;
    let first_sample = db.scene_links(scene).first_sample;
    let mut out = Vec::new();
    for (radar, channel) in RADAR_CHANNELS.iter().enumerate() {
        let Some(start) = db.sample_keyframe(first_sample, channel) else {
            continue;
        };
        let radar = u8::try_from(radar).unwrap_or(u8::MAX);
        for sd in chain_in_scene(db, scene, start)? {
            if db.channel(sd) != *channel {
                return Err(DatasetError::Inconsistent {
                    table: "sample_data",
                    token: db.sample_data()[sd].token.clone(),
                    message: format!(
                        "in the prev/next chain of {channel} but recorded by {}",
                        db.channel(sd)
                    ),
                });
            }
            let rec = &db.sample_data()[sd];
            let links = db.sample_data_links(sd);
            out.push(RadarSweep {
                token: rec.token.clone(),
                sample_data_index: sd,
                radar,
                timestamp_us: rec.timestamp,
                is_key_frame: rec.is_key_frame,
                sample_token: db.sample()[links.sample].token.clone(),
                path: db.data_path(sd),
                ego_from_sensor: *db.ego_from_sensor(links.calibrated_sensor),
                global_from_ego: *db.global_from_ego(links.ego_pose),
            });
        }
    }
    out.sort_by_key(|s| (s.timestamp_us, s.radar));
    Ok(out)
}

/// One annotated box (keyframe annotation, or interpolated by [`boxes_at`]), global frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Annotation {
    /// sample_annotation token (of the current annotation when interpolated).
    pub token: String,
    /// Token of the annotation's sample.
    pub sample_token: String,
    /// Instance token.
    pub instance_token: String,
    /// Category name, e.g. `vehicle.car`.
    pub category: String,
    /// Attribute names.
    pub attributes: Vec<String>,
    /// Visibility level, e.g. `v80-100`.
    pub visibility: String,
    /// Box centre, global frame (m).
    pub center_global_m: [f64; 3],
    /// Size `[w, l, h]` (m).
    pub size_wlh_m: [f64; 3],
    /// Orientation, global frame.
    pub rotation: UnitQuaternion<f64>,
    /// Lidar points in the box.
    pub num_lidar_pts: u32,
    /// Radar points in the box.
    pub num_radar_pts: u32,
    /// The devkit's `box_velocity` of the annotation (m/s, global frame; NaN where the devkit
    /// gives NaN).
    pub velocity_global_mps: [f64; 3],
}

impl Annotation {
    /// Ground speed ‖v_xy‖ (m/s); NaN where the velocity is NaN.
    pub fn speed_xy_mps(&self) -> f64 {
        self.velocity_global_mps[0].hypot(self.velocity_global_mps[1])
    }

    /// Yaw of the box heading in the global frame (rad).
    pub fn yaw_global_rad(&self) -> f64 {
        yaw_rad(&self.rotation)
    }

    /// The box footprint in the flat ego frame of `ego`.
    pub fn bev_footprint(&self, ego: &EgoPose2) -> BevBox {
        let c = ego.ego_from_world(self.center_global_m[0], self.center_global_m[1]);
        BevBox {
            center_m: c,
            yaw_rad: wrap_angle_rad(self.yaw_global_rad() - ego.yaw_rad),
            length_m: self.size_wlh_m[1],
            width_m: self.size_wlh_m[0],
        }
    }
}

/// A box footprint on the ground plane, in some 2-D frame (the flat ego frame for
/// [`Annotation::bev_footprint`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BevBox {
    /// Centre (m).
    pub center_m: [f64; 2],
    /// Heading (rad), the direction of the length axis.
    pub yaw_rad: f64,
    /// Extent along the heading (m) = `size[1]`.
    pub length_m: f64,
    /// Extent across the heading (m) = `size[0]`.
    pub width_m: f64,
}

impl BevBox {
    /// Whether a point lies inside or on the rectangle (inclusive, like `points_in_box`).
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        let (s, c) = self.yaw_rad.sin_cos();
        let dx = x_m - self.center_m[0];
        let dy = y_m - self.center_m[1];
        let along = c * dx + s * dy;
        let across = -s * dx + c * dy;
        along.abs() <= self.length_m / 2.0 && across.abs() <= self.width_m / 2.0
    }

    /// The four corners, counter-clockwise from front-left.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.yaw_rad.sin_cos();
        let (hl, hw) = (self.length_m / 2.0, self.width_m / 2.0);
        [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)].map(|(a, b)| {
            [
                self.center_m[0] + c * a - s * b,
                self.center_m[1] + s * a + c * b,
            ]
        })
    }
}

/// The devkit's `box_velocity` of annotation index `ann` (m/s, global frame).
pub fn box_velocity_index(db: &NuScenes, ann: usize, max_time_diff_s: f64) -> [f64; 3] {
    let links = db.annotation_links(ann);
    let nan = [f64::NAN; 3];
    if links.prev.is_none() && links.next.is_none() {
        return nan;
    }
    let first = links.prev.unwrap_or(ann);
    let last = links.next.unwrap_or(ann);
    let anns = db.sample_annotation();
    let t = |a: usize| 1e-6 * db.sample()[db.annotation_links(a).sample].timestamp as f64;
    let time_diff = t(last) - t(first);
    let limit = if links.prev.is_some() && links.next.is_some() {
        2.0 * max_time_diff_s
    } else {
        max_time_diff_s
    };
    if time_diff > limit {
        return nan;
    }
    let (p1, p0) = (anns[last].translation, anns[first].translation);
    [
        (p1[0] - p0[0]) / time_diff,
        (p1[1] - p0[1]) / time_diff,
        (p1[2] - p0[2]) / time_diff,
    ]
}

/// The devkit's `box_velocity` of an annotation token (m/s, global frame).
pub fn box_velocity(
    db: &NuScenes,
    annotation_token: &str,
    max_time_diff_s: f64,
) -> Result<[f64; 3], DatasetError> {
    let ann = db.sample_annotation().require_index(annotation_token)?;
    Ok(box_velocity_index(db, ann, max_time_diff_s))
}

/// The annotation at index `ann` as stored (keyframe box), with its devkit box velocity.
pub fn annotation(db: &NuScenes, ann: usize) -> Annotation {
    let rec = &db.sample_annotation()[ann];
    let links = db.annotation_links(ann);
    Annotation {
        token: rec.token.clone(),
        sample_token: rec.sample_token.clone(),
        instance_token: rec.instance_token.clone(),
        category: db.annotation_category(ann).to_owned(),
        attributes: links
            .attributes
            .iter()
            .map(|&a| db.attribute()[a].name.clone())
            .collect(),
        visibility: db.visibility()[links.visibility].level.clone(),
        center_global_m: rec.translation,
        size_wlh_m: rec.size,
        rotation: *db.annotation_rotation(ann),
        num_lidar_pts: rec.num_lidar_pts,
        num_radar_pts: rec.num_radar_pts,
        velocity_global_mps: box_velocity_index(db, ann, BOX_VELOCITY_MAX_TIME_DIFF_S),
    }
}

/// An annotated keyframe sample of a scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Keyframe {
    /// Sample token.
    pub token: String,
    /// Sample index in [`NuScenes::sample`].
    pub sample_index: usize,
    /// Sample timestamp (µs).
    pub timestamp_us: i64,
    /// The sample's annotations (file order).
    pub annotations: Vec<Annotation>,
}

/// The keyframe samples of a scene in time order, with their annotations.
pub fn scene_keyframes(db: &NuScenes, scene_name: &str) -> Result<Vec<Keyframe>, DatasetError> {
    let scene = db.scene_index(scene_name)?;
    Ok(db
        .scene_samples(scene)?
        .into_iter()
        .map(|s| Keyframe {
            token: db.sample()[s].token.clone(),
            sample_index: s,
            timestamp_us: db.sample()[s].timestamp,
            annotations: db
                .sample_annotations(s)
                .iter()
                .map(|&a| annotation(db, a))
                .collect(),
        })
        .collect())
}

/// The devkit's `get_boxes` for sample_data index `sd` (see the module doc).
///
/// Interpolated boxes keep the current annotation's token, attributes, visibility, point counts
/// and box velocity. When the previous and current sample share a timestamp the current boxes
/// are returned unchanged (the devkit would divide by zero).
pub fn boxes_at_index(db: &NuScenes, sd: usize) -> Vec<Annotation> {
    let rec = &db.sample_data()[sd];
    let cur = db.sample_data_links(sd).sample;
    let current: Vec<usize> = db.sample_annotations(cur).to_vec();
    let prev = db.sample_links(cur).prev;
    let (Some(prev), false) = (prev, rec.is_key_frame) else {
        return current.into_iter().map(|a| annotation(db, a)).collect();
    };
    let t0 = db.sample()[prev].timestamp;
    let t1 = db.sample()[cur].timestamp;
    if t1 == t0 {
        return current.into_iter().map(|a| annotation(db, a)).collect();
    }
    // Exactly the devkit's clamp: max(t0, min(t1, t)).
    let t = t0.max(t1.min(rec.timestamp));
    let amount = (t - t0) as f64 / (t1 - t0) as f64;
    let prev_by_instance: std::collections::HashMap<usize, usize> = db
        .sample_annotations(prev)
        .iter()
        .map(|&a| (db.annotation_links(a).instance, a))
        .collect();
    current
        .into_iter()
        .map(|a| {
            let mut out = annotation(db, a);
            if let Some(&p) = prev_by_instance.get(&db.annotation_links(a).instance) {
                let c0 = db.sample_annotation()[p].translation;
                let c1 = out.center_global_m;
                // numpy.interp's form: slope · (t − t0) + c0.
                for k in 0..3 {
                    let slope = (c1[k] - c0[k]) / (t1 - t0) as f64;
                    out.center_global_m[k] = slope * (t - t0) as f64 + c0[k];
                }
                out.rotation =
                    slerp_devkit(db.annotation_rotation(p), db.annotation_rotation(a), amount);
            }
            out
        })
        .collect()
}

/// The devkit's `get_boxes` for a sample_data token.
pub fn boxes_at(db: &NuScenes, sample_data_token: &str) -> Result<Vec<Annotation>, DatasetError> {
    let sd = db.sample_data().require_index(sample_data_token)?;
    Ok(boxes_at_index(db, sd))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// Hand-derived: a 2 m wide, 4.5 m long box heading +90° in a frame whose ego heads +90°
    /// has BEV yaw 0, so it extends ±2.25 m along ego x and ±1 m along ego y.
    #[test]
    fn footprint_uses_wlh() {
        let ann = Annotation {
            token: "a".into(),
            sample_token: "s".into(),
            instance_token: "i".into(),
            category: "vehicle.car".into(),
            attributes: vec![],
            visibility: "v80-100".into(),
            center_global_m: [10.0, 25.0, 1.0],
            size_wlh_m: [2.0, 4.5, 1.6],
            rotation: UnitQuaternion::from_axis_angle(&nalgebra::Vector3::z_axis(), FRAC_PI_2),
            num_lidar_pts: 1,
            num_radar_pts: 1,
            velocity_global_mps: [0.0; 3],
        };
        let ego = EgoPose2 {
            x_m: 10.0,
            y_m: 5.0,
            yaw_rad: FRAC_PI_2,
        };
        let b = ann.bev_footprint(&ego);
        // The box is 20 m ahead of the ego.
        assert!(
            (b.center_m[0] - 20.0).abs() < 1e-9 && b.center_m[1].abs() < 1e-9,
            "{b:?}"
        );
        assert!(b.yaw_rad.abs() < 1e-12);
        assert_eq!((b.length_m, b.width_m), (4.5, 2.0));
        // Inclusive up to the edges (1e-9 inside, to stay clear of rounding in the transform).
        assert!(b.contains(22.25 - 1e-9, 1.0 - 1e-9) && b.contains(17.75 + 1e-9, -1.0 + 1e-9));
        assert!(!b.contains(22.3, 0.0) && !b.contains(20.0, 1.05));
        let c = b.corners();
        assert!(
            (c[0][0] - 22.25).abs() < 1e-9 && (c[0][1] - 1.0).abs() < 1e-9,
            "{c:?}"
        );
    }
}
