//! Files the labeler writes: hard labels and DOGMaps as `.npy`, and paper-Fig.-2-style PNGs
//! (the corrected DOGMap and its ground truth side by side).
//!
//! - Labels: `uint8`, shape `(H, W) = (side, side)`, row `iy`, column `ix` (the grid's layout),
//!   values in [`dogm_core::grid::CellState`] channel order.
//! - DOGMap: `float32`, shape `(4, H, W)`, channel-major exactly as [`DogMap::planes`].
//! - PNG: one pixel per cell, `ix` to the right and `iy` upwards (image row `side − 1 − iy`), in
//!   the paper's colours: unknown gray, free green, static blue, dynamic yellow; side-by-side
//!   images are separated by a white bar.
//!
//! `.npy` encoding uses `npyz`, PNG encoding `image`; every file is written atomically.

use std::path::Path;

use dogm_core::grid::{DogMap, GridSpec, NUM_STATES};
use image::{Rgb, RgbImage};
use npyz::WriterBuilder;

use crate::error::LabelError;

/// Paper Fig. 2 colours, in channel order: unknown gray, free green, static blue, dynamic yellow.
pub const STATE_COLORS: [[u8; 3]; NUM_STATES] = [
    [128, 128, 128],
    [40, 170, 60],
    [40, 80, 230],
    [250, 210, 20],
];

/// Width (px) of the bar between side-by-side panels.
pub const SEPARATOR_PX: u32 = 4;

/// Output failures (I/O and encoding), naming the file.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Writing or encoding failed.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: std::path::PathBuf,
        /// Cause.
        message: String,
    },
    /// The data does not fit the grid.
    #[error(transparent)]
    Label(#[from] LabelError),
}

fn werr(path: &Path) -> impl Fn(String) -> OutputError + '_ {
    move |message| OutputError::Write {
        path: path.to_path_buf(),
        message,
    }
}

fn check_len(spec: &GridSpec, n: usize) -> Result<(), LabelError> {
    if n != spec.cells() {
        return Err(LabelError::LabelCount {
            got: n,
            expected: spec.cells(),
            side: spec.side(),
        });
    }
    Ok(())
}

/// `.npy` bytes of a C-order array.
pub fn npy_bytes<T>(shape: &[u64], data: &[T]) -> std::io::Result<Vec<u8>>
where
    T: npyz::AutoSerialize + Copy,
{
    let mut buf = Vec::new();
    {
        let mut w = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut buf)
            .begin_nd()?;
        w.extend(data.iter().copied())?;
        w.finish()?;
    }
    Ok(buf)
}

/// Writes hard labels as `uint8 (side, side)`.
pub fn write_labels_npy(path: &Path, spec: &GridSpec, labels: &[u8]) -> Result<(), OutputError> {
    check_len(spec, labels.len())?;
    let side = spec.side() as u64;
    let bytes = npy_bytes(&[side, side], labels).map_err(|e| werr(path)(e.to_string()))?;
    dogm_core::io::write_atomic(path, &bytes).map_err(|e| werr(path)(e.to_string()))
}

/// Writes a DOGMap's probability planes as `float32 (4, side, side)`.
pub fn write_map_npy(path: &Path, map: &DogMap) -> Result<(), OutputError> {
    check_len(&map.spec, map.planes.len() / NUM_STATES)?;
    let side = map.spec.side() as u64;
    let bytes = npy_bytes(&[NUM_STATES as u64, side, side], &map.planes)
        .map_err(|e| werr(path)(e.to_string()))?;
    dogm_core::io::write_atomic(path, &bytes).map_err(|e| werr(path)(e.to_string()))
}

/// One panel: a pixel per cell in [`STATE_COLORS`] (labels must be `< 4`).
pub fn labels_image(spec: &GridSpec, labels: &[u8]) -> Result<RgbImage, LabelError> {
    check_len(spec, labels.len())?;
    let side = spec.side();
    let mut img = RgbImage::new(side as u32, side as u32);
    for iy in 0..side {
        for ix in 0..side {
            let c = spec.index(ix, iy);
            let l = labels[c];
            let color = STATE_COLORS
                .get(usize::from(l))
                .ok_or(LabelError::BadLabel { cell: c, value: l })?;
            img.put_pixel(ix as u32, (side - 1 - iy) as u32, Rgb(*color));
        }
    }
    Ok(img)
}

/// Panels left to right with white bars between them (all panels of one grid).
pub fn side_by_side(spec: &GridSpec, panels: &[&[u8]]) -> Result<RgbImage, LabelError> {
    let side = spec.side() as u32;
    let n = panels.len() as u32;
    let width = n * side + n.saturating_sub(1) * SEPARATOR_PX;
    let mut out = RgbImage::from_pixel(width.max(1), side.max(1), Rgb([255, 255, 255]));
    for (i, labels) in panels.iter().enumerate() {
        let img = labels_image(spec, labels)?;
        let x0 = i as u32 * (side + SEPARATOR_PX);
        for (x, y, p) in img.enumerate_pixels() {
            out.put_pixel(x0 + x, y, *p);
        }
    }
    Ok(out)
}

/// Writes a PNG atomically.
pub fn write_png(path: &Path, img: &RgbImage) -> Result<(), OutputError> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| werr(path)(e.to_string()))?;
    dogm_core::io::write_atomic(path, &bytes).map_err(|e| werr(path)(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use dogm_core::grid::{EgoPose2, GridFrame};

    #[test]
    fn npy_header_and_payload() -> Result<(), Box<dyn std::error::Error>> {
        let spec = GridSpec::new(2.0, 1.0)?;
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("l.npy");
        write_labels_npy(&p, &spec, &[0, 1, 2, 3])?;
        let bytes = std::fs::read(&p)?;
        assert_eq!(&bytes[..6], b"\x93NUMPY");
        // npyz writes the shape as `(2, 2, )`, which numpy reads as (2, 2).
        let header = String::from_utf8_lossy(&bytes[10..bytes.len() - 4]);
        assert!(
            header.contains("'shape': (2, 2, )") && header.contains("|u1"),
            "{header}"
        );
        assert_eq!(&bytes[bytes.len() - 4..], &[0, 1, 2, 3]);
        let map = DogMap::filled(
            spec,
            GridFrame::Ego {
                pose: EgoPose2::default(),
            },
            [0.25; 4],
        );
        let q = dir.path().join("m.npy");
        write_map_npy(&q, &map)?;
        let raw = std::fs::read(&q)?;
        let arr = npyz::NpyFile::new(&raw[..])?;
        assert_eq!(arr.shape(), &[4, 2, 2]);
        let v: Vec<f32> = arr.into_vec()?;
        assert_eq!(v, vec![0.25; 16]);
        assert!(write_labels_npy(&p, &spec, &[0, 1]).is_err());
        Ok(())
    }

    #[test]
    fn png_layout_puts_iy_up_and_panels_side_by_side() -> Result<(), Box<dyn std::error::Error>> {
        let spec = GridSpec::new(2.0, 1.0)?;
        // cell (0,0) unknown, (1,0) free, (0,1) static, (1,1) dynamic.
        let a = [0u8, 1, 2, 3];
        let img = side_by_side(&spec, &[&a, &a])?;
        assert_eq!(img.dimensions(), (2 * 2 + SEPARATOR_PX, 2));
        assert_eq!(img.get_pixel(0, 1).0, STATE_COLORS[0]); // (0,0) at the bottom left
        assert_eq!(img.get_pixel(1, 0).0, STATE_COLORS[3]); // (1,1) at the top right
        assert_eq!(img.get_pixel(2, 0).0, [255, 255, 255]); // separator
        assert_eq!(img.get_pixel(2 + SEPARATOR_PX, 0).0, STATE_COLORS[2]);
        assert!(labels_image(&spec, &[0, 1, 9, 0]).is_err());
        Ok(())
    }
}
