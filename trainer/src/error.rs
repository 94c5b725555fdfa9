//! Typed errors of the trainer library.

use std::path::PathBuf;

/// Trainer errors.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Config problems (names the key).
    #[error(transparent)]
    Config(#[from] dogm_core::error::ConfigError),
    /// I/O on a run file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// Image encoding.
    #[error("{path}: {source}")]
    Image {
        /// The file.
        path: PathBuf,
        /// Cause.
        #[source]
        source: image::ImageError,
    },
}
