//! Errors of the embodiment stage. Every error names the file it is about and,
//! where the format gives one, the line and column, then what was wrong and
//! what was expected.

use std::fmt;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    pub line: usize,
    pub column: usize,
}

#[derive(Debug, Clone)]
pub struct EmbodimentError {
    pub file: PathBuf,
    pub location: Option<Location>,
    pub message: String,
}

impl EmbodimentError {
    pub fn new(file: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self { file: file.as_ref().to_path_buf(), location: None, message: message.into() }
    }
    pub fn at(file: impl AsRef<Path>, line: usize, column: usize, message: impl Into<String>) -> Self {
        Self { file: file.as_ref().to_path_buf(), location: Some(Location { line, column }), message: message.into() }
    }
    pub fn io(file: impl AsRef<Path>, what: &str, err: &std::io::Error) -> Self {
        let hint = match err.kind() {
            std::io::ErrorKind::NotFound => " (no such file)".to_string(),
            std::io::ErrorKind::PermissionDenied => " (permission denied)".to_string(),
            _ => String::new(),
        };
        Self::new(file, format!("cannot read {what}: {err}{hint}"))
    }
}

impl fmt::Display for EmbodimentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.location {
            Some(l) => write!(f, "{}:{}:{}: {}", self.file.display(), l.line, l.column, self.message),
            None => write!(f, "{}: {}", self.file.display(), self.message),
        }
    }
}

impl std::error::Error for EmbodimentError {}

pub type Result<T, E = EmbodimentError> = std::result::Result<T, E>;
