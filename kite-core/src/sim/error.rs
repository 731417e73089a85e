//! Errors of the simulation stage. Each names the file (task YAML, body YAML,
//! MJCF scene) or the item it is about, what was wrong and what was expected.

use std::fmt;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone)]
pub struct SimError {
    /// The file the error is about, where there is one.
    pub file: Option<PathBuf>,
    pub message: String,
}

impl SimError {
    pub fn new(message: impl Into<String>) -> Self {
        Self { file: None, message: message.into() }
    }
    pub fn in_file(file: impl AsRef<Path>, message: impl Into<String>) -> Self {
        Self { file: Some(file.as_ref().to_path_buf()), message: message.into() }
    }
    pub fn io(file: impl AsRef<Path>, what: &str, err: &std::io::Error) -> Self {
        Self::in_file(file, format!("cannot access {what}: {err}"))
    }
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.file {
            Some(p) => write!(f, "{}: {}", p.display(), self.message),
            None => write!(f, "{}", self.message),
        }
    }
}

impl std::error::Error for SimError {}

impl From<crate::embodiment::EmbodimentError> for SimError {
    fn from(e: crate::embodiment::EmbodimentError) -> Self {
        Self {
            file: Some(e.file.clone()),
            message: match &e.location {
                Some(l) => format!("line {} column {}: {}", l.line, l.column, e.message),
                None => e.message.clone(),
            },
        }
    }
}

pub type Result<T, E = SimError> = std::result::Result<T, E>;
