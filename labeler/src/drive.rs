//! Runs the DOGM over one scene and hands back what the labeler and the evaluator need at each
//! keyframe: the map's hard labels (and, on request, the full map), the detected objects, and
//! the keyframe's annotations as [`LabelBox`]es in the world frame.
//!
//! A small driver around [`dogm_core::filter::Dogm`] and [`dogm_core::dataset`]: cycles from
//! [`scene_cycles`], one [`Dogm::step`] per cycle, at every keyframe cycle (the reference sweep
//! is a keyframe) a snapshot. The random stream is `Pcg64::seed_from_u64(seed ⊕ fnv1a(scene))`,
//! so a scene's run does not depend on which scenes ran before it.

use dogm_core::corrector::Corrector;
use dogm_core::dataset::{Annotation, CycleConfig, NuScenes, scene_cycles, scene_keyframes};
use dogm_core::error::{DatasetError, FilterError};
use dogm_core::filter::{DetectedObject, Dogm, DogmParams};
use dogm_core::grid::{DogMap, EgoPose2, GridFrame, GridSpec};
use rand::SeedableRng;

use crate::boxes::LabelBox;

/// Failures of a scene run.
#[derive(Debug, thiserror::Error)]
pub enum DriveError {
    /// Reading the scene.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The filter rejected a cycle.
    #[error("scene {scene}, cycle at {timestamp_us} µs: {source}")]
    Filter {
        /// Scene name.
        scene: String,
        /// Cycle time.
        timestamp_us: i64,
        /// Cause.
        #[source]
        source: FilterError,
    },
}

/// One annotation as the labeler and evaluator see it.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyframeBox {
    /// Footprint, speed and category, world frame.
    pub footprint: LabelBox,
    /// `num_lidar_pts + num_radar_pts`.
    pub num_pts: u32,
}

/// The state of the run at one keyframe.
#[derive(Debug, Clone)]
pub struct KeyframeSnapshot {
    /// Sample token.
    pub sample_token: String,
    /// Keyframe (cycle) time (µs).
    pub timestamp_us: i64,
    /// Flat ego pose of the cycle.
    pub ego: EgoPose2,
    /// Frame of the map's cells (the filter's world-aligned grid).
    pub frame: GridFrame,
    /// Hard labels of the DOGMap.
    pub labels: Vec<u8>,
    /// The whole map (world-aligned filter grid), if requested.
    pub map: Option<DogMap>,
    /// The map in the ego-rotated view of the cycle's pose, if requested (training targets are
    /// labelled in this view: boxes via `LabelBox::world_to_grid_frame(&ego_map.frame)`).
    pub ego_map: Option<DogMap>,
    /// The `4·K × side × side` input stack of the cycle (current + K−1 previous maps in the
    /// current ego view), if requested: exactly what the corrector received when one ran,
    /// otherwise the engine's history after the step.
    pub stack: Option<Vec<f32>>,
    /// The cycle's distance to the nearest current measurement per cell (m, filter grid,
    /// `+∞` beyond the fusion's `d_min` neighbourhood), if requested.
    pub d_meas_m: Option<Vec<f32>>,
    /// The filter's objects at this cycle.
    pub objects: Vec<DetectedObject>,
    /// The keyframe's annotations.
    pub boxes: Vec<KeyframeBox>,
}

/// What to keep per keyframe.
#[derive(Debug, Clone, Copy, Default)]
pub struct DriveOptions {
    /// Keep the full [`DogMap`] (4 planes) and not only the hard labels.
    pub keep_maps: bool,
    /// Run HDBSCAN object extraction at keyframes.
    pub objects: bool,
    /// Keep the ego-rotated view of the map ([`KeyframeSnapshot::ego_map`]).
    pub ego_view: bool,
    /// Keep the K-map input stack with this K (0 = none; at most `dogm.history_len`).
    pub stack_len: usize,
    /// Keep the cycle's `d_meas` plane ([`KeyframeSnapshot::d_meas_m`]).
    pub d_meas: bool,
}

/// A world-frame label box from a dataset annotation.
pub fn annotation_box(a: &Annotation) -> KeyframeBox {
    let r = a.rotation.quaternion();
    KeyframeBox {
        footprint: LabelBox::from_nuscenes(
            a.center_global_m,
            a.size_wlh_m,
            [r.w, r.i, r.j, r.k],
            [a.velocity_global_mps[0], a.velocity_global_mps[1]],
            &a.category,
        ),
        num_pts: a.num_lidar_pts.saturating_add(a.num_radar_pts),
    }
}

/// 64-bit FNV-1a of a string (seeding only).
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Runs the DOGM (optionally with a corrector) over `scene` and snapshots every keyframe.
#[allow(clippy::too_many_arguments)]
pub fn run_scene(
    db: &NuScenes,
    scene: &str,
    cycle_cfg: &CycleConfig,
    spec: GridSpec,
    params: &DogmParams,
    seed: u64,
    mut corrector: Option<&mut dyn Corrector>,
    opts: DriveOptions,
    mut on_cycle: impl FnMut(usize, usize),
) -> Result<Vec<KeyframeSnapshot>, DriveError> {
    let cycles = scene_cycles(db, scene, cycle_cfg)?;
    let keyframes = scene_keyframes(db, scene)?;
    let filter_err = |timestamp_us: i64| {
        move |source: FilterError| DriveError::Filter {
            scene: scene.to_owned(),
            timestamp_us,
            source,
        }
    };
    let mut dogm = Dogm::new(spec, params.clone()).map_err(filter_err(0))?;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ fnv1a(scene));
    let mut out = Vec::with_capacity(keyframes.len());
    for (i, cycle) in cycles.iter().enumerate() {
        let c: Option<&mut dyn Corrector> = match &mut corrector {
            Some(c) => Some(&mut **c),
            None => None,
        };
        let map = dogm
            .step(cycle, &mut rng, c)
            .map_err(filter_err(cycle.timestamp_us))?;
        on_cycle(i + 1, cycles.len());
        let Some(token) = &cycle.keyframe_sample_token else {
            continue;
        };
        let Some(kf) = keyframes.iter().find(|k| &k.token == token) else {
            continue;
        };
        let labels = map.argmax_states();
        let frame = map.frame;
        let map_copy = opts.keep_maps.then(|| map.clone());
        let ego_map = opts.ego_view.then(|| dogm.ego_view_map());
        let stack = match (opts.stack_len, dogm.corrector_stack()) {
            (0, _) => None,
            (_, Some(s)) => Some(s.to_vec()),
            (k, None) => Some(dogm.history().stack(&cycle.ego, k)),
        };
        let d_meas_m = opts.d_meas.then(|| dogm.measurement().d_meas_m().to_vec());
        let objects = if opts.objects {
            dogm.objects().map_err(filter_err(cycle.timestamp_us))?
        } else {
            Vec::new()
        };
        out.push(KeyframeSnapshot {
            sample_token: token.clone(),
            timestamp_us: cycle.timestamp_us,
            ego: cycle.ego,
            frame,
            labels,
            map: map_copy,
            ego_map,
            stack,
            d_meas_m,
            objects,
            boxes: kf.annotations.iter().map(annotation_box).collect(),
        });
    }
    Ok(out)
}
