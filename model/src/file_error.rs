//! The error of every file the model reads (robot descriptions, motions): it always names
//! the file, and for content problems the item and what is wrong with it.

use std::path::PathBuf;

/// A file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("{file}: {item}: {problem}")]
    Invalid {
        file: PathBuf,
        item: String,
        problem: String,
    },
}

impl FileError {
    /// The item the error is about (`link 'hand'`, `keyframe 3 (t = 1.2)`…), if any.
    pub fn item(&self) -> Option<&str> {
        match self {
            FileError::Invalid { item, .. } => Some(item),
            _ => None,
        }
    }
}
