//! The finite-horizon optimal control problem (11) on the prediction model f̂ = f + g, solved by
//! sequential linearisation: SQP with a line search on an ℓ₁ merit function (exact Newton QPs
//! where the model has second derivatives and the reduced Hessian is positive definite, see
//! `convexify`; Gauss–Newton otherwise), or a real-time iteration (one QP per call). The QPs are the sparse multiple-shooting form, solved
//! by Clarabel (`qp`, the only module that imports it).

mod convexify;
mod model;
mod multistart;
mod newton;
mod problem;
mod qp;
mod riccati;
mod sqp;
#[cfg(test)]
mod test_cases;
mod tuning;

pub use model::{Compensated, Compensator};
pub use multistart::{better, EarlyDrop, Multistart, MultistartOptions};
pub use problem::{Mode, MpcProblem, MpcSettings, Reference, SolveOptions, WarmStart};
pub use sqp::{Mpc, Progress, Solution, Status};
