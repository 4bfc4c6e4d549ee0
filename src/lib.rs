//! etmpc: learning-aided event-triggered model predictive control.
//!
//! The pure Rust core. Python bindings live behind the `python` feature in
//! [`python`] and contain no numerical logic.

pub mod bounds;
pub mod error;
pub mod lssvr;
pub mod mpc;
pub mod systems;

#[cfg(feature = "python")]
mod python;

pub use error::{BoundsError, LssvrError, MpcError};
pub use lssvr::{Kernel, Lssvr, LssvrParams, OnlineLssvr, OnlineParams};
