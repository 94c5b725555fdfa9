//! nuScenes data layer: schema, loader, `.pcd` codec, scene iteration, boxes.
//!
//! - [`schema`]: the 13 JSON tables as serde structs (exact nuScenes field names);
//! - [`pcd`]: the radar `.pcd` decoder/encoder and the devkit's point filters.

pub mod pcd;
pub mod schema;

pub use pcd::{PointFilter, RadarPoint, decode, encode, read_pcd};
