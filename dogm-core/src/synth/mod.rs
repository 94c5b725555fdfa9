//! Synthetic nuScenes-format dataset generator.
