//! The error type of `jpp-core`.

/// Misuse of the API or malformed input. Outcomes of a solve (no
/// convergence, infeasibility) are not errors: see [`crate::solver::Status`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A slice has the wrong length.
    #[error("{what} has {got} elements, expected {expected}")]
    SizeMismatch {
        /// Which argument.
        what: String,
        /// The length expected.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// A lower bound exceeds its upper bound, or a bound is NaN.
    #[error("{what}: bound {index} has lower {lower} > upper {upper} (or a NaN)")]
    InvalidBounds {
        /// Which bounds.
        what: String,
        /// The offending index.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// A binding names a variable the problem does not have.
    #[error("{what} binds variable {index}, but the problem has {num_vars}")]
    NoSuchVariable {
        /// Which binding.
        what: String,
        /// The variable index.
        index: usize,
        /// Variables in the problem.
        num_vars: usize,
    },
    /// A solver option is out of range.
    #[error("solver option {name} = {value} is out of range")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
