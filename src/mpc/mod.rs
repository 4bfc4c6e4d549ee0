//! The finite-horizon optimal control problem (11) on the prediction model f̂ = f + g, solved by
//! sequential linearisation: Gauss–Newton SQP with a line search on an ℓ₁ merit function, or a
//! real-time iteration (one QP per call). The QPs are the sparse multiple-shooting form, solved
//! by Clarabel (`qp`, the only module that imports it).

mod convexify;
mod model;
mod problem;
mod qp;
mod sqp;

pub use model::{Compensated, PredictionModel};
pub use problem::{MpcProblem, MpcSettings, Mode};
pub use sqp::{Mpc, Solution, Status};
