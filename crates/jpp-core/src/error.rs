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
    /// A URDF could not be read or used.
    #[error("{file}: {element}: {reason}")]
    Urdf {
        /// The file (or `<string>`).
        file: String,
        /// The element at fault, e.g. `joint 'elbow'` or `link 'palm' mesh 'palm.stl'`.
        element: String,
        /// What is wrong.
        reason: String,
    },
    /// No link or joint of that name.
    #[error("the robot has no {kind} named '{name}'")]
    UnknownName {
        /// `link` or `joint`.
        kind: &'static str,
        /// The name asked for.
        name: String,
    },
    /// The base link is not an ancestor of the tip link.
    #[error("'{base}' is not an ancestor of '{tip}': no serial chain between them")]
    NotAChain {
        /// Base link.
        base: String,
        /// Tip link.
        tip: String,
    },
    /// Input data that cannot be used (an empty or non-finite cloud, …).
    #[error("{0}")]
    InvalidInput(String),
    /// A model file is missing, corrupt or does not have the expected shape.
    #[error("{file}: {reason}")]
    Model {
        /// The file.
        file: String,
        /// What is wrong.
        reason: String,
    },
    /// A signed distance field could not be built or queried.
    #[error("signed distance field: {0}")]
    Sdf(#[from] jpp_sdf::Error),
    /// A solver option is out of range.
    #[error("solver option {name} = {value} is out of range")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

impl Error {
    pub(crate) fn urdf(source: &str, element: &str, reason: impl std::fmt::Display) -> Self {
        Error::Urdf { file: source.to_string(), element: element.to_string(), reason: reason.to_string() }
    }
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
