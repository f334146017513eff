//! Field paths into a spec document, such as `models.tcn.kernel` or `seeds[1]`.
//!
//! Every error names the field it is about with a [`FieldPath`]; the [`crate::source`] map
//! turns the same path into a line and column. Keys that are not plain identifiers (a sweep key
//! such as `tcn.lr` holds a dot) are written in double quotes, so `sweep.grid."tcn.lr"[1]` is
//! unambiguous.

use std::fmt;

/// One step of a [`FieldPath`].
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Segment {
    /// A mapping key.
    Key(String),
    /// A sequence index, from 0.
    Index(usize),
}

/// A path from the document root to a field.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct FieldPath(Vec<Segment>);

impl FieldPath {
    /// The document root.
    pub fn root() -> Self {
        Self(Vec::new())
    }

    /// A path of mapping keys, e.g. `FieldPath::keys(["models", "tcn"])`.
    pub fn keys<'a>(keys: impl IntoIterator<Item = &'a str>) -> Self {
        Self(
            keys.into_iter()
                .map(|k| Segment::Key(k.to_string()))
                .collect(),
        )
    }

    /// This path extended by a key.
    pub fn key(&self, key: &str) -> Self {
        let mut p = self.clone();
        p.0.push(Segment::Key(key.to_string()));
        p
    }

    /// This path extended by a sequence index.
    pub fn index(&self, index: usize) -> Self {
        let mut p = self.clone();
        p.0.push(Segment::Index(index));
        p
    }

    /// This path followed by `other`.
    pub fn join(&self, other: &FieldPath) -> Self {
        let mut p = self.clone();
        p.0.extend(other.0.iter().cloned());
        p
    }

    /// The segments, root first.
    pub fn segments(&self) -> &[Segment] {
        &self.0
    }

    pub fn is_root(&self) -> bool {
        self.0.is_empty()
    }

    /// The path without its last segment (the root stays the root).
    pub fn parent(&self) -> Self {
        let mut p = self.clone();
        p.0.pop();
        p
    }

    /// Whether `prefix` is this path or one of its ancestors.
    pub fn starts_with(&self, prefix: &FieldPath) -> bool {
        self.0.starts_with(&prefix.0)
    }

    /// Converts the path that serde_path_to_error tracked. Enum variants become keys, because a
    /// variant is written as a one-key mapping (`k-fold: {..}`); unknown segments end the path.
    pub(crate) fn from_serde(path: &serde_path_to_error::Path) -> Self {
        use serde_path_to_error::Segment as S;
        let mut out = Vec::new();
        for seg in path.iter() {
            match seg {
                S::Map { key } => out.push(Segment::Key(key.clone())),
                S::Enum { variant } => out.push(Segment::Key(variant.clone())),
                S::Seq { index } => out.push(Segment::Index(*index)),
                S::Unknown => break,
            }
        }
        Self(out)
    }
}

fn is_plain(key: &str) -> bool {
    !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

impl fmt::Display for FieldPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, seg) in self.0.iter().enumerate() {
            match seg {
                Segment::Key(k) => {
                    if i > 0 {
                        f.write_str(".")?;
                    }
                    if is_plain(k) {
                        f.write_str(k)?;
                    } else {
                        write!(f, "{k:?}")?;
                    }
                }
                Segment::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn displays_keys_indices_and_quoted_keys() {
        let p = FieldPath::keys(["sweep", "grid", "tcn.lr"]).index(1);
        assert_eq!(p.to_string(), r#"sweep.grid."tcn.lr"[1]"#);
        assert_eq!(
            FieldPath::keys(["models", "tcn", "kernel"]).to_string(),
            "models.tcn.kernel"
        );
        assert_eq!(FieldPath::keys(["seeds"]).index(0).to_string(), "seeds[0]");
        assert_eq!(FieldPath::root().to_string(), "");
    }

    #[test]
    fn prefixes() {
        let p = FieldPath::keys(["a", "b"]);
        assert!(p.key("c").starts_with(&p));
        assert!(!p.starts_with(&p.key("c")));
        assert_eq!(p.key("c").parent(), p);
    }
}
