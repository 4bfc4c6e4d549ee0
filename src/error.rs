//! One error enum per subsystem. Every message names the argument at fault.

use thiserror::Error;

/// Errors of the LSSVR compensator (fit, predict, sliding window, persistence).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum LssvrError {
    /// A user-supplied argument has the wrong shape, sign or value.
    #[error("{arg}: {reason}")]
    InvalidArgument { arg: &'static str, reason: String },
    /// predict/jacobian/... called before any data was seen.
    #[error("this model is not fitted yet: call fit() (or update()) first")]
    NotFitted,
    /// A saved model could not be read back.
    #[error("not a saved etmpc model: {0}")]
    Format(String),
    /// The linear algebra failed although the input was valid (should not happen: K + I/c is SPD).
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// The model would not fit in memory (checked before allocating).
    #[error("{0}")]
    OutOfMemory(String),
}

impl LssvrError {
    pub(crate) fn invalid(arg: &'static str, reason: impl Into<String>) -> Self {
        Self::InvalidArgument { arg, reason: reason.into() }
    }
}

pub type Result<T, E = LssvrError> = std::result::Result<T, E>;

/// Errors of the bounds and trigger computations.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BoundsError {
    /// A user-supplied argument has the wrong shape, sign or value.
    #[error("{arg}: {reason}")]
    InvalidArgument { arg: &'static str, reason: String },
}

impl BoundsError {
    pub(crate) fn invalid(arg: &'static str, reason: impl Into<String>) -> Self {
        Self::InvalidArgument { arg, reason: reason.into() }
    }
}

/// A failure of a system or prediction model (user code, or the compensator).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// The evaluation failed (user code raised, the compensator failed, NaN came out).
    #[error("{0}")]
    Failed(String),
    /// The model returned something of the wrong shape or kind (a mistake in the model).
    #[error("{0}")]
    Invalid(String),
    /// User code raised (an exception, Ctrl-C): the solve stops and the caller gets it, unlike
    /// a `Failed` trial point, which the line search only rejects.
    #[error("{0}")]
    Raised(String),
}

impl From<String> for ModelError {
    fn from(s: String) -> Self {
        Self::Failed(s)
    }
}

/// Errors of the MPC (problem set-up and the prediction model).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MpcError {
    /// A user-supplied argument has the wrong shape, sign or value.
    #[error("{arg}: {reason}")]
    InvalidArgument { arg: &'static str, reason: String },
    /// The prediction model (a user-written system or the compensator) failed.
    #[error("prediction model: {0}")]
    Model(String),
    /// The prediction model returned output of the wrong shape or kind.
    #[error("{0}")]
    InvalidModel(String),
    /// The solve was cancelled from outside (`SolveOptions::cancel`), e.g. by Ctrl-C.
    #[error("the solve was interrupted")]
    Interrupted,
}

impl From<ModelError> for MpcError {
    fn from(e: ModelError) -> Self {
        match e {
            ModelError::Failed(s) | ModelError::Raised(s) => Self::Model(s),
            ModelError::Invalid(s) => Self::InvalidModel(s),
        }
    }
}

impl MpcError {
    pub(crate) fn invalid(arg: &'static str, reason: impl Into<String>) -> Self {
        Self::InvalidArgument { arg, reason: reason.into() }
    }
}
