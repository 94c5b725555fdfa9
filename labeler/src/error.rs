//! Typed errors of the labeler library.

use dogm_core::error::{ConfigError, GridError};

/// Anything the labeler can reject.
#[derive(Debug, thiserror::Error)]
pub enum LabelError {
    /// The `[labeler]` config section is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// Grid geometry problem (e.g. a label vector that does not fit the grid).
    #[error(transparent)]
    Grid(#[from] GridError),
    /// The hard-label vector does not have one entry per cell.
    #[error("label vector has {got} entries, grid {side}×{side} needs {expected}")]
    LabelCount {
        /// Entries given.
        got: usize,
        /// `spec.cells()`.
        expected: usize,
        /// Cells per side.
        side: usize,
    },
    /// A hard label outside `0..4`.
    #[error(
        "cell {cell}: label {value} is not a cell state (0 unknown, 1 free, 2 static, 3 dynamic)"
    )]
    BadLabel {
        /// Linear cell index.
        cell: usize,
        /// The offending value.
        value: u8,
    },
    /// A box with non-finite or negative geometry.
    #[error("box {index} ({category}): {reason}")]
    InvalidBox {
        /// Position in the box slice.
        index: usize,
        /// Its category.
        category: String,
        /// What is wrong.
        reason: String,
    },
}
