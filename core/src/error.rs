//! The library's error types: every variant names the file or the input it is about, so a
//! pipeline TD reading a log line knows what to fix without a debugger.

use std::path::{Path, PathBuf};

/// What went wrong, and where.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The capture manifest is unreadable, violates the schema, or contradicts itself.
    #[error("{}: {message}", path.display())]
    Manifest {
        /// The manifest file.
        path: PathBuf,
        /// What is wrong, including where in the document.
        message: String,
    },
    /// An image file is missing, unreadable, truncated or does not fit the capture.
    #[error("{}: {message}", path.display())]
    Image {
        /// The image file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// A file system operation failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder involved.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The colour schedule cannot be solved (for example identical colours everywhere).
    #[error("colour schedule: {0}")]
    Schedule(String),
    /// A colour space or conversion failed, with no file to name.
    #[error(transparent)]
    Colour(#[from] ColourError),
    /// An argument or an in-memory input is not valid.
    #[error("{0}")]
    Invalid(String),
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn manifest(path: &Path, message: impl Into<String>) -> Self {
        Error::Manifest { path: path.to_path_buf(), message: message.into() }
    }

    pub(crate) fn image(path: &Path, message: impl Into<String>) -> Self {
        Error::Image { path: path.to_path_buf(), message: message.into() }
    }

    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Error::Io { path: path.to_path_buf(), source }
    }
}

/// What a colour question can fail on; the messages are what a TD reads, callers add the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ColourError {
    /// A name that is no colour space, alias or role of the system.
    #[error("unknown colour space {name:?}{context}")]
    UnknownSpace {
        /// The name asked for.
        name: String,
        /// Where it was looked up and what was there (`" in <config>; closest: A, B"`).
        context: String,
        /// The closest names the system knows, best first (for "did you mean").
        closest: Vec<String>,
    },
    /// The system lacks something the pipeline needs (a role, a space).
    #[error("{0}")]
    Missing(String),
    /// OpenColorIO refused a transform, a processor or a lookup.
    #[error("{0}")]
    Ocio(String),
    /// The image to convert is not RGB.
    #[error("expected an RGB image")]
    NotRgb,
    /// A colour temperature outside the locus fit.
    #[error("{kelvin} K is outside 1667–25000 K")]
    Temperature {
        /// The temperature asked for.
        kelvin: f64,
    },
}
