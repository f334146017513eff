//! The crate's error type and the located diagnostics inside it.
//!
//! Every problem with a spec is a [`Diagnostic`]: the file, the 1-based line and column, the
//! field path and what was expected, written like a compiler's message:
//!
//! ```text
//! experiments/x.yaml:12:5: models.tcn.kernel: kernel must be >= 1, got 0
//! ```
//!
//! Parsing stops at the first syntax or type error (serde cannot go on past it); validation
//! reports every problem it finds, in file order.

use crate::path::FieldPath;
use crate::source::SourceMap;
use std::fmt;
use std::path::PathBuf;

/// One located problem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostic {
    pub file: String,
    pub line: usize,
    pub column: usize,
    /// The field the problem is about; the root for a problem with the whole document.
    pub path: FieldPath,
    pub message: String,
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}: ", self.file, self.line, self.column)?;
        if !self.path.is_root() {
            write!(f, "{}: ", self.path)?;
        }
        f.write_str(&self.message)
    }
}

/// One or more problems, in file order; displayed one per line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Diagnostics(Vec<Diagnostic>);

impl Diagnostics {
    pub fn as_slice(&self) -> &[Diagnostic] {
        &self.0
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("\n")?;
            }
            write!(f, "{d}")?;
        }
        Ok(())
    }
}

/// Everything that can go wrong between a spec file and its planned runs.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("cannot read {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The spec is malformed or impossible (for this dataset); each problem is located.
    #[error("{0}")]
    Invalid(Diagnostics),
}

impl SpecError {
    /// The located problems (none for an I/O error).
    pub fn diagnostics(&self) -> &[Diagnostic] {
        match self {
            SpecError::Invalid(d) => d.as_slice(),
            SpecError::Io { .. } => &[],
        }
    }
}

/// Problems collected during validation, located at the end against the file.
#[derive(Debug, Default)]
pub(crate) struct Problems(Vec<(FieldPath, String)>);

impl Problems {
    pub(crate) fn push(&mut self, path: FieldPath, message: impl Into<String>) {
        self.0.push((path, message.into()));
    }

    pub(crate) fn len(&self) -> usize {
        self.0.len()
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    pub(crate) fn into_vec(self) -> Vec<(FieldPath, String)> {
        self.0
    }

    /// `Ok(())` when there are no problems, else the located error.
    pub(crate) fn finish(self, source: &SourceMap) -> Result<(), SpecError> {
        if self.0.is_empty() {
            return Ok(());
        }
        Err(located(source, self.0))
    }
}

/// Locates problems against `source`, sorted by position (stable for one position).
pub(crate) fn located(source: &SourceMap, problems: Vec<(FieldPath, String)>) -> SpecError {
    let mut out: Vec<Diagnostic> = problems
        .into_iter()
        .map(|(path, message)| {
            let pos = source.locate(&path);
            Diagnostic {
                file: source.file().to_string(),
                line: pos.line,
                column: pos.column,
                path,
                message,
            }
        })
        .collect();
    // The same problem can arise many times (a bad swept value in every grid point).
    let mut seen = std::collections::HashSet::new();
    out.retain(|d| seen.insert((d.path.clone(), d.message.clone())));
    out.sort_by_key(|d| (d.line, d.column));
    SpecError::Invalid(Diagnostics(out))
}

/// A single problem about `path` at an explicit position (a duplicate key's second occurrence).
pub(crate) fn located_at(
    source: &SourceMap,
    path: FieldPath,
    pos: crate::source::Pos,
    message: String,
) -> SpecError {
    SpecError::Invalid(Diagnostics(vec![Diagnostic {
        file: source.file().to_string(),
        line: pos.line,
        column: pos.column,
        path,
        message,
    }]))
}

/// A single problem at an explicit position (syntax errors, whose position serde_yaml knows).
pub(crate) fn at(source: &SourceMap, line: usize, column: usize, message: String) -> SpecError {
    SpecError::Invalid(Diagnostics(vec![Diagnostic {
        file: source.file().to_string(),
        line,
        column,
        path: FieldPath::root(),
        message,
    }]))
}
