//! # trainer
//!
//! The incremental training regime of paper §III-B.3 (Fig. 3): stages of growing scene segments
//! (2 s → 20 s), each regenerating its data by running the DOGM with the previous stage's network
//! in the loop ([`datagen`]), a replay buffer across stages ([`replay`]), weighted cross-entropy
//! (dogm-net), per-stage validation with the evaluator's Table II/III code, checkpoints and
//! `--resume` ([`run`]).

pub mod config;
pub mod datagen;
pub mod error;
pub mod log;
pub mod plot;
pub mod replay;
pub mod run;
pub mod segments;

pub use config::TrainConfig;
pub use error::TrainError;
