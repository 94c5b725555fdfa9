//! Typed errors of dogm-core. One enum per concern; [`Error`] wraps them all.
//! Every variant names what went wrong and where (file, table, token, line, key).

use std::path::PathBuf;

/// Any dogm-core error.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Grid geometry.
    #[error(transparent)]
    Grid(#[from] GridError),
    /// Config files.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// nuScenes tables and scenes.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Radar `.pcd` files.
    #[error(transparent)]
    Pcd(#[from] PcdError),
    /// Synthetic dataset generation.
    #[error(transparent)]
    Synth(#[from] SynthError),
    /// The DOGM filter.
    #[error(transparent)]
    Filter(#[from] FilterError),
    /// A state corrector.
    #[error(transparent)]
    Corrector(#[from] CorrectorError),
}

/// Invalid grid geometry.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GridError {
    /// Extent not positive and finite.
    #[error("grid extent_m must be positive and finite, got {0}")]
    InvalidExtent(f32),
    /// Resolution not positive and finite.
    #[error("grid resolution_m must be positive and finite, got {0}")]
    InvalidResolution(f32),
    /// Extent is not a whole number of cells.
    #[error("grid extent_m {extent_m} is not a whole number of {resolution_m} m cells")]
    NotWholeCells {
        /// Extent (m).
        extent_m: f32,
        /// Resolution (m).
        resolution_m: f32,
    },
    /// Two grids that must match do not.
    #[error("grid mismatch: {0}")]
    Mismatch(String),
}

/// Config file problems.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// Could not read or write the file.
    #[error("config {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Not valid TOML.
    #[error("config {path}: invalid TOML: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (with line and column).
        message: String,
    },
    /// A top-level section no crate owns.
    #[error("config {path}: unknown section [{section}] (known: grid, dataset, dogm, synth, labeler, net, train, eval)")]
    UnknownSection {
        /// The file.
        path: PathBuf,
        /// The offending name.
        section: String,
    },
    /// A section failed to deserialise (unknown key, wrong type …).
    #[error("config {path}, section [{section}]: {message}")]
    Section {
        /// The file.
        path: PathBuf,
        /// The section.
        section: String,
        /// serde's message (names the key).
        message: String,
    },
    /// A value deserialised but is not valid.
    #[error("config key {key}: {message}")]
    Invalid {
        /// Dotted key, e.g. `dogm.bayes.p_min`.
        key: String,
        /// Why.
        message: String,
    },
}

/// nuScenes table / scene problems. (Owned by the dataset module.)
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// I/O on a dataset file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
}

/// Radar `.pcd` problems. (Owned by the dataset module.)
#[derive(Debug, thiserror::Error)]
pub enum PcdError {
    /// I/O on the file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
}

/// Synthetic dataset problems. (Owned by the synth module.)
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// I/O while writing the dataset.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
}

/// DOGM filter problems. (Owned by the filter module.)
#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    /// Input that the filter cannot use (NaN pose, detection index out of range …).
    #[error("invalid cycle input: {0}")]
    InvalidInput(String),
    /// A cycle's timestamp is older than the previous one.
    #[error("cycle timestamp {timestamp_us} µs is before the previous cycle's {previous_us} µs")]
    TimeWentBack {
        /// This cycle (µs).
        timestamp_us: i64,
        /// The previous cycle (µs).
        previous_us: i64,
    },
    /// A buffer or map has the wrong size or grid.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A corrector wants more history than the engine keeps.
    #[error("corrector wants {wanted} maps of history but dogm.history_len is {kept}")]
    HistoryTooShort {
        /// Corrector's K.
        wanted: usize,
        /// Configured K.
        kept: usize,
    },
    /// The corrector failed.
    #[error(transparent)]
    Corrector(#[from] CorrectorError),
    /// The corrector returned non-finite or negative probabilities.
    #[error("corrector output is not a probability map: {0}")]
    BadCorrectorOutput(String),
    /// Object clustering failed.
    #[error("object clustering: {0}")]
    Clustering(String),
}

/// An error reported by a [`crate::corrector::Corrector`] implementation.
#[derive(Debug, thiserror::Error)]
#[error("corrector: {0}")]
pub struct CorrectorError(pub String);
