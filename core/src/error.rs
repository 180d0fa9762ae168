//! The library's one error type: every variant names the file or the input it is about, so a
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
