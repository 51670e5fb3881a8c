//! The crate's error type for everything above the ODE layer: bad input (parameters,
//! profiles, scenario files, options) and solver failures.

use std::path::PathBuf;

use crate::ode::SolverError;
use crate::report::Short;

/// What went wrong in a simulation, a study or while reading its input.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A model parameter or option breaks its rule.
    #[error("invalid {name} = {value}: {reason}")]
    InvalidParameter {
        /// The field, as named in a scenario file.
        name: String,
        /// Its value.
        value: String,
        /// The rule it breaks.
        reason: String,
    },
    /// The stick profile is not usable.
    #[error("invalid stick profile: {0}")]
    InvalidProfile(String),
    /// A scenario file could not be parsed.
    #[error("{path}: {message}")]
    ScenarioFile {
        /// The file (or `<string>`).
        path: String,
        /// What is wrong, with the line where the parser knows it.
        message: String,
    },
    /// No built-in scenario has this name (a name without `/` that does not end in `.toml`
    /// is never read as a file).
    #[error(
        "unknown scenario '{0}': the built-ins are seed, full-stop, realistic; for a file, write ./{0} (a path with '/' or ending in .toml is a file)"
    )]
    UnknownScenario(String),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The system's reason.
        source: std::io::Error,
    },
    /// This build does not have what was asked for (the CVODE backend without `sundials`).
    #[error("{0}")]
    Unsupported(String),
    /// The run would store more trajectory rows than allowed (checked before any work).
    #[error(
        "the run would store about {} rows ({detail}), more than the limit of {limit} (--max-rows); raise --output-step or --max-rows",
        Short(*rows)
    )]
    TooManyRows {
        /// The estimate.
        rows: f64,
        /// The limit.
        limit: u64,
        /// Where the estimate comes from.
        detail: String,
    },
    /// The integration failed.
    #[error("solver failed: {0}")]
    Solver(#[from] SolverError),
}

impl Error {
    /// An [`Error::InvalidParameter`].
    pub fn invalid(
        name: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        Error::InvalidParameter {
            name: name.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// Whether the user's input is at fault (exit code 2), rather than the solver (1).
    pub fn is_input_error(&self) -> bool {
        // Everything but a failed integration is about what the user gave (files, values,
        // options); a solver that rejects an option is that too.
        match self {
            Error::Solver(e) => matches!(e, SolverError::InvalidOption { .. }),
            _ => true,
        }
    }
}

/// Result alias for the crate's API.
pub type Result<T, E = Error> = std::result::Result<T, E>;
