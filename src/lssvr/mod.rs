//! Least-squares support vector regression: the disturbance compensator g of Section V.
//!
//! With H = K + I/c (SPD) factored once as L Lᵀ, the bordered KKT system
//! `[0 1ᵀ; 1 H] [b; α] = [0; y]` is solved by H η = 1, H ν = Y, b = 1ᵀν / 1ᵀη, α = ν − η bᵀ
//! (Suykens et al., 2002). All outputs share the factor.

mod batch;
mod data;
mod dual;
mod expansion;
mod fixed_size;
mod kernel;
mod simd;
mod window;

pub use batch::{Lssvr, LssvrParams};
pub use data::Rows;
pub use expansion::{Expansion, InputScaling};
pub use fixed_size::{FixedSizeLssvr, FixedSizeParams, CANDIDATES_PER_PROTOTYPE, CHUNK, DEFAULT_PROTOTYPES, DEFAULT_TOL};
pub use kernel::Kernel;
pub use simd::Centers;
pub use window::{OnlineLssvr, OnlineParams};
