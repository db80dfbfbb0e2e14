//! One error type for everything the user can get wrong: it names the file, line or argument.

use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    /// Something wrong inside a file the user gave us.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    File {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },
    /// A command-line argument or parameter that cannot be used.
    #[error("argument {name}: {message}")]
    Argument { name: String, message: String },
}

impl InputError {
    pub fn file(path: &Path, line: Option<usize>, message: impl Into<String>) -> Self {
        InputError::File {
            path: path.to_path_buf(),
            line,
            message: message.into(),
        }
    }
    pub fn arg(name: impl Into<String>, message: impl Into<String>) -> Self {
        InputError::Argument {
            name: name.into(),
            message: message.into(),
        }
    }
}

pub type Result<T, E = InputError> = std::result::Result<T, E>;
