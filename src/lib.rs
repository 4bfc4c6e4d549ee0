//! etmpc: learning-aided event-triggered model predictive control.
//!
//! The pure Rust core. Python bindings live behind the `python` feature in
//! `src/python/` (a private module) and contain no numerical logic.

// Stage loops index several arrays (A, B, offsets, bounds) by one stage index; iterator
// chains over four zipped slices read worse than the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod bounds;
pub mod error;
pub mod lssvr;
pub mod mpc;
mod parallel;
pub mod systems;

#[cfg(feature = "python")]
mod python;

pub use error::{BoundsError, LssvrError, MpcError};
pub use lssvr::{FixedSizeLssvr, FixedSizeParams, Kernel, Lssvr, LssvrParams, OnlineLssvr, OnlineParams};
