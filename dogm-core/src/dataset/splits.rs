//! Scene splits: the devkit's predefined lists for real nuScenes versions, and a pure naming
//! rule for the synthetic versions.
//!
//! - Real versions: `mini_train`, `mini_val` (v1.0-mini), `train`, `val` (v1.0-trainval) and
//!   `test` (v1.0-test) are the devkit's scene-name lists (`nuscenes/utils/splits.py`, stored as
//!   data in `splits_data.rs`). [`split_scenes`] returns the listed scenes present in the loaded
//!   version, in the list's order, and fails only if none is present.
//! - Synthetic versions are named `v1.0-synthetic-<name>` and their scenes `synth-NNNN`.
//!   Membership is a pure function of the number: `val` = scenes with `NNNN % 5 == 4`, `train` =
//!   the rest (10 scenes → 8 train / 2 val, like v1.0-mini). Scenes are returned in file order.

use super::db::NuScenes;
use super::splits_data;
use crate::error::DatasetError;

/// Prefix of synthetic dataset versions.
pub const SYNTHETIC_VERSION_PREFIX: &str = "v1.0-synthetic-";

/// Prefix of synthetic scene names (`synth-NNNN`).
pub const SYNTHETIC_SCENE_PREFIX: &str = "synth-";

/// Split names of real nuScenes versions.
pub const REAL_SPLITS: [&str; 5] = ["train", "val", "test", "mini_train", "mini_val"];

/// Split names of synthetic versions.
pub const SYNTHETIC_SPLITS: [&str; 2] = ["train", "val"];

/// Whether a version name denotes a synthetic dataset.
pub fn is_synthetic_version(version: &str) -> bool {
    version.starts_with(SYNTHETIC_VERSION_PREFIX)
}

/// The number `NNNN` of a synthetic scene name `synth-NNNN` (exactly four digits).
pub fn synthetic_scene_number(name: &str) -> Option<u32> {
    let digits = name.strip_prefix(SYNTHETIC_SCENE_PREFIX)?;
    if digits.len() == 4 && digits.bytes().all(|b| b.is_ascii_digit()) {
        digits.parse().ok()
    } else {
        None
    }
}

/// The synthetic split (`"train"` or `"val"`) of scene number `n`.
pub fn synthetic_split_of(n: u32) -> &'static str {
    if n % 5 == 4 { "val" } else { "train" }
}

/// The devkit's scene names of a real split, or `None` for an unknown split name.
pub fn real_split_names(split: &str) -> Option<Vec<String>> {
    let nums: &[u16] = match split {
        "train" => &splits_data::TRAIN,
        "val" => &splits_data::VAL,
        "test" => &splits_data::TEST,
        "mini_train" => &splits_data::MINI_TRAIN,
        "mini_val" => &splits_data::MINI_VAL,
        _ => return None,
    };
    Some(nums.iter().map(|n| format!("scene-{n:04}")).collect())
}

/// Scene names of `split` in the loaded version (see the module doc for the rules).
pub fn split_scenes(db: &NuScenes, split: &str) -> Result<Vec<String>, DatasetError> {
    let version = db.version();
    let scenes: Vec<String> = if is_synthetic_version(version) {
        if !SYNTHETIC_SPLITS.contains(&split) {
            return Err(DatasetError::UnknownSplit {
                version: version.to_owned(),
                split: split.to_owned(),
                known: SYNTHETIC_SPLITS.join(", "),
            });
        }
        let mut out = Vec::new();
        for name in db.scene_names() {
            let n = synthetic_scene_number(name).ok_or_else(|| {
                DatasetError::BadSyntheticSceneName {
                    version: version.to_owned(),
                    name: name.to_owned(),
                }
            })?;
            if synthetic_split_of(n) == split {
                out.push(name.to_owned());
            }
        }
        out
    } else {
        let names = real_split_names(split).ok_or_else(|| DatasetError::UnknownSplit {
            version: version.to_owned(),
            split: split.to_owned(),
            known: REAL_SPLITS.join(", "),
        })?;
        names
            .into_iter()
            .filter(|n| db.scene_index(n).is_ok())
            .collect()
    };
    if scenes.is_empty() {
        return Err(DatasetError::EmptySplit {
            version: version.to_owned(),
            split: split.to_owned(),
        });
    }
    Ok(scenes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Golden: spec §1 (devkit splits.py): trainval = 700 train + 150 val, test 150, and the
    /// v1.0-mini lists.
    #[test]
    fn devkit_lists() {
        assert_eq!(real_split_names("train").map(|v| v.len()), Some(700));
        assert_eq!(real_split_names("val").map(|v| v.len()), Some(150));
        assert_eq!(real_split_names("test").map(|v| v.len()), Some(150));
        assert_eq!(
            real_split_names("mini_train"),
            Some(
                [
                    "scene-0061",
                    "scene-0553",
                    "scene-0655",
                    "scene-0757",
                    "scene-0796",
                    "scene-1077",
                    "scene-1094",
                    "scene-1100"
                ]
                .map(String::from)
                .to_vec()
            )
        );
        assert_eq!(
            real_split_names("mini_val"),
            Some(vec!["scene-0103".to_owned(), "scene-0916".to_owned()])
        );
        assert_eq!(real_split_names("bogus"), None);
        // The three trainval/test lists are disjoint and cover 1000 scenes.
        let mut all: Vec<String> = ["train", "val", "test"]
            .iter()
            .flat_map(|s| real_split_names(s).unwrap_or_default())
            .collect();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), 1000);
    }

    #[test]
    fn synthetic_rule() {
        assert_eq!(synthetic_scene_number("synth-0004"), Some(4));
        assert_eq!(synthetic_scene_number("synth-004"), None);
        assert_eq!(synthetic_scene_number("scene-0004"), None);
        let val: Vec<u32> = (0..10)
            .filter(|&n| synthetic_split_of(n) == "val")
            .collect();
        assert_eq!(val, vec![4, 9]);
        assert!(is_synthetic_version("v1.0-synthetic-mini"));
        assert!(!is_synthetic_version("v1.0-mini"));
    }
}
