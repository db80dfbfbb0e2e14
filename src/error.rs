//! One error type for everything the user can get wrong: it names the file, line or argument.

use std::fmt;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub enum InputError {
    /// Something wrong inside a file the user gave us.
    File {
        path: PathBuf,
        line: Option<usize>,
        message: String,
    },
    /// A command-line argument or parameter that cannot be used.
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

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InputError::File {
                path,
                line: Some(line),
                message,
            } => write!(f, "{}:{}: {}", path.display(), line, message),
            InputError::File {
                path,
                line: None,
                message,
            } => write!(f, "{}: {}", path.display(), message),
            InputError::Argument { name, message } => write!(f, "argument {name}: {message}"),
        }
    }
}

impl std::error::Error for InputError {}

pub type Result<T, E = InputError> = std::result::Result<T, E>;
