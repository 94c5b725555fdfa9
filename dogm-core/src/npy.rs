//! `.npy` files for grids (crate `npyz`): DogMaps and generic `C × H × W` f32 / `H × W` u8 arrays.
//!
//! Layout: C order (row-major), little-endian. A DogMap is written as `4 × H × W` float32 with
//! channel order **0 unknown, 1 free, 2 static, 3 dynamic** ([`crate::grid::CellState`]),
//! `H` = rows = `iy`, `W` = columns = `ix` of the map's frame — exactly [`DogMap::planes`]. In
//! an ego-rotated view ([`crate::grid::GridFrame::Ego`]) `ix` runs forward (+x) and `iy` to the
//! left (+y), ego at the centre; in numpy, `a[s, iy, ix]`. Label maps are `H × W` uint8 with the
//! same channel indices as values. Files are written atomically (temp file + rename).

use std::io::Cursor;
use std::path::Path;

use npyz::WriterBuilder;

use crate::error::FilterError;
use crate::grid::{DogMap, GridSpec, NUM_STATES};

fn io_err(path: &Path, source: std::io::Error) -> FilterError {
    FilterError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn npy_err(path: &Path, message: impl Into<String>) -> FilterError {
    FilterError::Npy {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn write_array<T: npyz::AutoSerialize + Copy>(
    path: &Path,
    shape: &[u64],
    data: &[T],
) -> Result<(), FilterError> {
    let expected: u64 = shape.iter().product();
    if expected != data.len() as u64 {
        return Err(npy_err(
            path,
            format!(
                "shape {shape:?} needs {expected} values, got {}",
                data.len()
            ),
        ));
    }
    let mut bytes = Vec::with_capacity(128 + std::mem::size_of_val(data));
    {
        let mut w = npyz::WriteOptions::<T>::new()
            .default_dtype()
            .shape(shape)
            .writer(&mut bytes)
            .begin_nd()
            .map_err(|e| io_err(path, e))?;
        w.extend(data.iter().copied())
            .map_err(|e| io_err(path, e))?;
        w.finish().map_err(|e| io_err(path, e))?;
    }
    crate::io::write_atomic(path, &bytes).map_err(|e| io_err(path, e))
}

fn read_array<T: npyz::Deserialize>(path: &Path) -> Result<(Vec<usize>, Vec<T>), FilterError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let file = npyz::NpyFile::new(Cursor::new(bytes)).map_err(|e| io_err(path, e))?;
    if file.order() != npyz::Order::C {
        return Err(npy_err(path, "Fortran-order arrays are not supported"));
    }
    let shape: Vec<usize> = file.shape().iter().map(|d| *d as usize).collect();
    let dtype = file.dtype();
    let data = file
        .into_vec::<T>()
        .map_err(|e| npy_err(path, format!("dtype {dtype:?}: {e}")))?;
    Ok((shape, data))
}

/// Writes a `C × H × W` float32 array.
pub fn write_chw_f32(path: &Path, shape: [usize; 3], data: &[f32]) -> Result<(), FilterError> {
    let s = shape.map(|d| d as u64);
    write_array(path, &s, data)
}

/// Reads a 3-D float32 array; returns its shape `[C, H, W]` and values.
pub fn read_chw_f32(path: &Path) -> Result<([usize; 3], Vec<f32>), FilterError> {
    let (shape, data) = read_array::<f32>(path)?;
    match shape[..] {
        [c, h, w] => Ok(([c, h, w], data)),
        _ => Err(npy_err(
            path,
            format!("expected a 3-D array, got shape {shape:?}"),
        )),
    }
}

/// Writes an `H × W` uint8 label map.
pub fn write_hw_u8(path: &Path, shape: [usize; 2], data: &[u8]) -> Result<(), FilterError> {
    let s = shape.map(|d| d as u64);
    write_array(path, &s, data)
}

/// Reads a 2-D uint8 array; returns its shape `[H, W]` and values.
pub fn read_hw_u8(path: &Path) -> Result<([usize; 2], Vec<u8>), FilterError> {
    let (shape, data) = read_array::<u8>(path)?;
    match shape[..] {
        [h, w] => Ok(([h, w], data)),
        _ => Err(npy_err(
            path,
            format!("expected a 2-D array, got shape {shape:?}"),
        )),
    }
}

/// Writes a DogMap's probabilities as `4 × H × W` float32 (see module doc).
pub fn write_dogmap(path: &Path, map: &DogMap) -> Result<(), FilterError> {
    let side = map.spec.side();
    write_chw_f32(path, [NUM_STATES, side, side], &map.planes)
}

/// Reads `4 × H × W` probabilities written by [`write_dogmap`] and checks them against `spec`.
pub fn read_dogmap_planes(path: &Path, spec: &GridSpec) -> Result<Vec<f32>, FilterError> {
    let (shape, data) = read_chw_f32(path)?;
    let side = spec.side();
    if shape != [NUM_STATES, side, side] {
        return Err(npy_err(
            path,
            format!("expected shape [4, {side}, {side}] for {spec:?}, got {shape:?}"),
        ));
    }
    Ok(data)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridFrame;

    #[test]
    fn dogmap_roundtrip_and_layout() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let spec = GridSpec::new(3.0, 1.0)?;
        let mut m = DogMap::filled(
            spec,
            GridFrame::World {
                origin_cell: [0, 0],
            },
            [0.25; 4],
        );
        m.set_probs(spec.index(2, 1), [0.1, 0.2, 0.3, 0.4]);
        let p = dir.path().join("m.npy");
        write_dogmap(&p, &m)?;
        let back = read_dogmap_planes(&p, &spec)?;
        assert_eq!(back, m.planes);
        // C order: index = s·H·W + iy·W + ix.
        assert_eq!(back[3 * 9 + 3 + 2], 0.4);
        // The header says float32, shape (4, 3, 3).
        let raw = std::fs::read(&p)?;
        let head = String::from_utf8_lossy(&raw[..80]);
        assert!(
            head.contains("'<f4'") && head.contains("(4, 3, 3"),
            "{head}"
        );
        assert!(read_dogmap_planes(&p, &GridSpec::new(4.0, 1.0)?).is_err());
        Ok(())
    }

    #[test]
    fn labels_roundtrip_and_errors() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("l.npy");
        write_hw_u8(&p, [2, 3], &[0, 1, 2, 3, 2, 1])?;
        assert_eq!(read_hw_u8(&p)?, ([2, 3], vec![0, 1, 2, 3, 2, 1]));
        assert!(read_chw_f32(&p).is_err());
        assert!(write_hw_u8(&p, [2, 2], &[0; 3]).is_err());
        assert!(read_hw_u8(&dir.path().join("missing.npy")).is_err());
        Ok(())
    }
}
