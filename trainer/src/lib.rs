//! # trainer
//!
//! The incremental training regime of paper §III-B.3: stages of growing scene segments
//! (2 s → 20 s), each regenerating its data by running the DOGM with the previous stage's network
//! in the loop, a replay buffer across stages, weighted cross-entropy.

pub mod config;
pub mod error;
pub mod plot;
pub mod replay;
pub mod segments;

pub use config::TrainConfig;
pub use error::TrainError;
