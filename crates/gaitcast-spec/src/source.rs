//! Where each field of a spec file is: field path → line and column.
//!
//! serde_yaml reports positions for syntax errors only; once a document is a
//! [`serde_yaml::Value`], positions are gone, yet most errors (a wrong type found while
//! deserialising from the `Value`, an impossible value, a feature missing from the dataset) are
//! found after that. So the text is read a second time by an event parser with source spans
//! (saphyr-parser), and the position of every mapping key and every sequence item is recorded
//! under its [`FieldPath`]. An error about a field that does not exist in the file (a missing
//! field, a default) is placed at its nearest ancestor that does.
//!
//! Lines and columns are 1-based, as editors show them.

use crate::path::FieldPath;
use saphyr_parser::{Event, Parser, Span};
use std::collections::HashMap;
use std::collections::hash_map::Entry;

/// A 1-based line and column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub struct Pos {
    pub line: usize,
    pub column: usize,
}

impl Pos {
    /// The start of the file.
    pub const START: Pos = Pos { line: 1, column: 1 };

    fn of(span: &Span) -> Pos {
        // saphyr's lines are 1-based and its columns 0-based.
        Pos {
            line: span.start.line().max(1),
            column: span.start.col() + 1,
        }
    }
}

/// The positions of the fields of one file.
#[derive(Debug, Clone, Default)]
pub struct SourceMap {
    file: String,
    positions: HashMap<FieldPath, Pos>,
    /// Keys that occur twice in one mapping: the path and the second occurrence.
    duplicates: Vec<(FieldPath, Pos)>,
}

enum Frame {
    Map {
        path: FieldPath,
        key: Option<String>,
    },
    Seq {
        path: FieldPath,
        next: usize,
    },
    /// A complex (non-scalar) mapping key, skipped with its nesting depth.
    Skip(usize),
}

impl SourceMap {
    /// Indexes `text`. A document the event parser cannot read gives the positions found
    /// before the problem; the syntax error itself is reported by serde_yaml.
    pub fn build(file: &str, text: &str) -> SourceMap {
        let mut map = SourceMap {
            file: file.to_string(),
            ..SourceMap::default()
        };
        let mut stack: Vec<Frame> = Vec::new();
        let mut documents = 0usize;
        let mut parser = Parser::new_from_str(text);
        while let Some(Ok((event, span))) = parser.next_event() {
            let pos = Pos::of(&span);
            match event {
                Event::DocumentStart(_) => {
                    documents += 1;
                    if documents > 1 {
                        // serde_yaml rejects several documents; only the first is indexed.
                        break;
                    }
                }
                Event::MappingStart(..) | Event::SequenceStart(..) => {
                    let is_map = matches!(event, Event::MappingStart(..));
                    if let Some(Frame::Skip(depth)) = stack.last_mut() {
                        *depth += 1;
                        continue;
                    }
                    match map.node(&mut stack, pos) {
                        Some(path) => stack.push(if is_map {
                            Frame::Map { path, key: None }
                        } else {
                            Frame::Seq { path, next: 0 }
                        }),
                        None => stack.push(Frame::Skip(1)),
                    }
                }
                Event::MappingEnd | Event::SequenceEnd => match stack.last_mut() {
                    Some(Frame::Skip(depth)) if *depth > 1 => *depth -= 1,
                    Some(Frame::Skip(_)) => {
                        stack.pop();
                        // The skipped complex key now awaits its value.
                        if let Some(Frame::Map { key, .. }) = stack.last_mut() {
                            *key = Some("?".to_string());
                        }
                    }
                    _ => {
                        stack.pop();
                    }
                },
                Event::Scalar(value, ..) => {
                    if matches!(stack.last(), Some(Frame::Skip(_))) {
                        continue;
                    }
                    if let Some(Frame::Map {
                        path,
                        key: key @ None,
                    }) = stack.last_mut()
                    {
                        let field = path.key(&value);
                        *key = Some(value.into_owned());
                        match map.positions.entry(field) {
                            Entry::Occupied(e) => map.duplicates.push((e.key().clone(), pos)),
                            Entry::Vacant(e) => {
                                e.insert(pos);
                            }
                        }
                    } else {
                        map.node(&mut stack, pos);
                    }
                }
                Event::Alias(_) => match stack.last_mut() {
                    Some(Frame::Skip(_)) => {}
                    // An alias used as a key: its value follows under a placeholder key.
                    Some(Frame::Map {
                        key: key @ None, ..
                    }) => *key = Some("*".to_string()),
                    _ => {
                        map.node(&mut stack, pos);
                    }
                },
                Event::StreamEnd => break,
                _ => {}
            }
        }
        map
    }

    /// Records a value node at `pos` and returns its path, or `None` when the node is a complex
    /// mapping key (which is skipped).
    fn node(&mut self, stack: &mut [Frame], pos: Pos) -> Option<FieldPath> {
        match stack.last_mut() {
            None => {
                self.positions.entry(FieldPath::root()).or_insert(pos);
                Some(FieldPath::root())
            }
            Some(Frame::Map { key: None, .. }) => None,
            Some(Frame::Map { path, key }) => {
                let field = path.key(key.as_deref().unwrap_or("?"));
                *key = None;
                // A mapping value is located at its key, recorded already.
                Some(field)
            }
            Some(Frame::Seq { path, next }) => {
                let field = path.index(*next);
                *next += 1;
                self.positions.insert(field.clone(), pos);
                Some(field)
            }
            Some(Frame::Skip(_)) => None,
        }
    }

    /// The file name used in messages.
    pub fn file(&self) -> &str {
        &self.file
    }

    /// The position of `path` itself, if the file has it.
    pub fn exact(&self, path: &FieldPath) -> Option<Pos> {
        self.positions.get(path).copied()
    }

    /// The position of `path`, or of its nearest ancestor in the file, or the file's start.
    pub fn locate(&self, path: &FieldPath) -> Pos {
        let mut p = path.clone();
        loop {
            if let Some(pos) = self.positions.get(&p) {
                return *pos;
            }
            if p.is_root() {
                return Pos::START;
            }
            p = p.parent();
        }
    }

    /// The first key that occurs twice in one mapping, with its second position.
    pub fn first_duplicate(&self) -> Option<&(FieldPath, Pos)> {
        self.duplicates.iter().min_by_key(|(_, pos)| *pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(map: &SourceMap, path: &FieldPath) -> (usize, usize) {
        let p = map.exact(path).expect("path is indexed");
        (p.line, p.column)
    }

    #[test]
    fn block_and_flow_positions() {
        let text = "name: x\nmodels:\n  tcn:\n    kernel: 5\n    channels: [16, 32]\nfolds: { k-fold: { k: 2, seed: 3 } }\nseeds:\n  - 0\n  - 1\n";
        let m = SourceMap::build("f.yaml", text);
        assert_eq!(at(&m, &FieldPath::keys(["name"])), (1, 1));
        assert_eq!(
            at(&m, &FieldPath::keys(["models", "tcn", "kernel"])),
            (4, 5)
        );
        assert_eq!(
            at(&m, &FieldPath::keys(["models", "tcn", "channels"]).index(1)),
            (5, 20)
        );
        assert_eq!(
            at(&m, &FieldPath::keys(["folds", "k-fold", "seed"])),
            (6, 26)
        );
        assert_eq!(at(&m, &FieldPath::keys(["seeds"]).index(1)), (9, 5));
    }

    #[test]
    fn falls_back_to_the_nearest_ancestor() {
        let m = SourceMap::build("f.yaml", "a:\n  b: 1\n");
        let p = m.locate(&FieldPath::keys(["a", "c", "d"]));
        assert_eq!((p.line, p.column), (1, 1));
        let p = m.locate(&FieldPath::keys(["a", "b"]));
        assert_eq!((p.line, p.column), (2, 3));
        let p = m.locate(&FieldPath::keys(["zzz"]));
        assert_eq!(p, Pos::START);
    }

    #[test]
    fn records_duplicates_and_survives_complex_keys() {
        let m = SourceMap::build("f.yaml", "a: 1\n? [x, y]\n: 2\nb: {c: 1}\na: 3\n");
        let (path, pos) = m.first_duplicate().expect("a duplicate");
        assert_eq!(path, &FieldPath::keys(["a"]));
        assert_eq!((pos.line, pos.column), (5, 1));
        assert_eq!(at(&m, &FieldPath::keys(["b", "c"])), (4, 5));
    }

    #[test]
    fn quoted_keys_with_dots() {
        let m = SourceMap::build(
            "f.yaml",
            "sweep:\n  grid:\n    \"tcn.lr\": [1, 2]\n    tcn.kernel: [3]\n",
        );
        assert_eq!(
            at(&m, &FieldPath::keys(["sweep", "grid", "tcn.lr"]).index(1)),
            (3, 19)
        );
        assert_eq!(
            at(&m, &FieldPath::keys(["sweep", "grid", "tcn.kernel"])),
            (4, 5)
        );
    }
}
