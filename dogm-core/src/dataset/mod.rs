//! nuScenes data layer: schema, loader, `.pcd` codec, scene iteration, boxes.
