//! Files the labeler writes: hard labels and DOGMaps as `.npy`, and paper-Fig.-2-style PNGs
//! (the DOGMap and its ground truth side by side).
//!
//! A thin layer over dogm-core's writers, so that every crate writes the same formats:
//! - Labels: `uint8`, shape `(H, W) = (side, side)`, row `iy`, column `ix` (the grid's layout),
//!   values in [`dogm_core::grid::CellState`] channel order ([`dogm_core::npy::write_hw_u8`]).
//! - DOGMap: `float32`, shape `(4, H, W)`, channel-major exactly as [`DogMap::planes`]
//!   ([`dogm_core::npy::write_dogmap`]).
//! - PNG: the paper's colours ([`dogm_core::render::Palette::Paper`]: unknown gray, free green,
//!   static blue, dynamic yellow), oriented as [`Orientation::for_frame`] says (world maps north
//!   up, ego views forward up), labelled panels side by side ([`compose_panels`]).
//!
//! Every file is written atomically (temp file + rename).

use std::path::Path;

use dogm_core::error::FilterError;
use dogm_core::grid::{DogMap, GridFrame, GridSpec, NUM_STATES};
use dogm_core::render::{Orientation, RenderOptions, compose_panels, render_labels};
use image::RgbImage;

use crate::error::LabelError;

/// Output failures: encoding and I/O (naming the file), or data that does not fit the grid.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Writing or encoding failed (the message names the file).
    #[error(transparent)]
    Write(#[from] FilterError),
    /// The data does not fit the grid.
    #[error(transparent)]
    Label(#[from] LabelError),
}

fn check_labels(spec: &GridSpec, labels: &[u8]) -> Result<(), LabelError> {
    if labels.len() != spec.cells() {
        return Err(LabelError::LabelCount {
            got: labels.len(),
            expected: spec.cells(),
            side: spec.side(),
        });
    }
    match labels.iter().position(|&l| usize::from(l) >= NUM_STATES) {
        Some(cell) => Err(LabelError::BadLabel {
            cell,
            value: labels[cell],
        }),
        None => Ok(()),
    }
}

/// Writes hard labels as `uint8 (side, side)`.
pub fn write_labels_npy(path: &Path, spec: &GridSpec, labels: &[u8]) -> Result<(), OutputError> {
    check_labels(spec, labels)?;
    let side = spec.side();
    Ok(dogm_core::npy::write_hw_u8(path, [side, side], labels)?)
}

/// Writes a DOGMap's probability planes as `float32 (4, side, side)`.
pub fn write_map_npy(path: &Path, map: &DogMap) -> Result<(), OutputError> {
    Ok(dogm_core::npy::write_dogmap(path, map)?)
}

/// Labelled panels of hard-label maps of one grid, left to right (labels must be `< 4`).
pub fn side_by_side(
    spec: &GridSpec,
    frame: &GridFrame,
    panels: &[(&str, &[u8])],
) -> Result<RgbImage, LabelError> {
    let orientation = Orientation::for_frame(frame);
    let opts = RenderOptions {
        scale: if spec.side() < 200 { 2 } else { 1 },
        ..RenderOptions::default()
    };
    let images = panels
        .iter()
        .map(|(name, labels)| {
            check_labels(spec, labels)?;
            Ok((
                *name,
                render_labels(labels, spec.side(), orientation, &opts),
            ))
        })
        .collect::<Result<Vec<_>, LabelError>>()?;
    let refs: Vec<(&str, &RgbImage)> = images.iter().map(|(n, i)| (*n, i)).collect();
    Ok(compose_panels(&refs))
}

/// Writes a PNG atomically.
pub fn write_png(path: &Path, img: &RgbImage) -> Result<(), OutputError> {
    Ok(dogm_core::render::save_png(path, img)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dogm_core::grid::EgoPose2;
    use dogm_core::render::PAPER_COLORS;

    #[test]
    fn npy_files_round_trip_and_bad_labels_are_rejected() -> Result<(), Box<dyn std::error::Error>>
    {
        let spec = GridSpec::new(2.0, 1.0)?;
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("l.npy");
        write_labels_npy(&p, &spec, &[0, 1, 2, 3])?;
        let (shape, back) = dogm_core::npy::read_hw_u8(&p)?;
        assert_eq!((shape, back), ([2, 2], vec![0, 1, 2, 3]));
        let map = DogMap::filled(
            spec,
            GridFrame::Ego {
                pose: EgoPose2::default(),
            },
            [0.25; 4],
        );
        let q = dir.path().join("m.npy");
        write_map_npy(&q, &map)?;
        assert_eq!(
            dogm_core::npy::read_dogmap_planes(&q, &spec)?,
            vec![0.25; 16]
        );
        assert!(matches!(
            write_labels_npy(&p, &spec, &[0, 1]),
            Err(OutputError::Label(LabelError::LabelCount { got: 2, .. }))
        ));
        assert!(matches!(
            write_labels_npy(&p, &spec, &[0, 1, 7, 0]),
            Err(OutputError::Label(LabelError::BadLabel {
                cell: 2,
                value: 7
            }))
        ));
        Ok(())
    }

    #[test]
    fn panels_show_each_map_in_paper_colours() -> Result<(), Box<dyn std::error::Error>> {
        let spec = GridSpec::new(2.0, 1.0)?;
        let frame = GridFrame::World {
            origin_cell: [0, 0],
        };
        let a = [3u8; 4];
        let b = [1u8; 4];
        let img = side_by_side(&spec, &frame, &[("dogm", &a), ("gt", &b)])?;
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        // Two cells per side at scale 2: 16 pixels per panel.
        assert_eq!(count(PAPER_COLORS[3]), 16);
        assert_eq!(count(PAPER_COLORS[1]), 16);
        assert!(side_by_side(&spec, &frame, &[("x", &[0, 1, 9, 0])]).is_err());
        Ok(())
    }
}
