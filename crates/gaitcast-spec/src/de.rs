//! Deserialising raw structs from a [`serde_yaml::Value`] with the field path of any error.
//!
//! Enums are written as YAML users expect: a unit variant as a plain string
//! (`folds: leave-one-user-out`), a variant with data as a one-key mapping
//! (`folds: { k-fold: { k: 5, seed: 0 } }`). serde_yaml 0.9 alone wants YAML tags (`!k-fold`)
//! for the latter, so every document goes through `singleton_map_recursive`.

use crate::path::FieldPath;
use serde::de::DeserializeOwned;

/// Deserialises `value`; an error comes back with its path below `prefix` and a message.
pub(crate) fn from_value<T: DeserializeOwned>(
    value: serde_yaml::Value,
    prefix: &FieldPath,
) -> Result<T, (FieldPath, String)> {
    let mut track = serde_path_to_error::Track::new();
    let de = serde_path_to_error::Deserializer::new(value, &mut track);
    serde_yaml::with::singleton_map_recursive::deserialize(de).map_err(|e: serde_yaml::Error| {
        let path = prefix.join(&FieldPath::from_serde(&track.path()));
        (path, plain_message(&e.to_string()))
    })
}

/// serde's message with Rust type names replaced by words a spec author knows.
pub(crate) fn plain_message(message: &str) -> String {
    let mut m = message.to_string();
    for (rust, plain) in [
        ("expected i64", "expected an integer"),
        ("expected u64", "expected a non-negative integer"),
        ("expected f64", "expected a number"),
        ("expected a boolean", "expected true or false"),
        (
            "Value::Tagged enum",
            "one-key mapping such as `{ variant: ... }`",
        ),
    ] {
        m = m.replace(rust, plain);
    }
    m
}

/// serde_yaml's message for a syntax error, without the position it also carries.
pub(crate) fn strip_position(message: &str) -> String {
    let mut out = String::with_capacity(message.len());
    let mut rest = message;
    while let Some(i) = rest.find(" at line ") {
        out.push_str(&rest[..i]);
        let tail = &rest[i + " at line ".len()..];
        let digits = tail.chars().take_while(char::is_ascii_digit).count();
        let after = &tail[digits..];
        match after.strip_prefix(" column ") {
            Some(col) if digits > 0 => {
                let d = col.chars().take_while(char::is_ascii_digit).count();
                rest = &col[d..];
            }
            _ => {
                out.push_str(" at line ");
                rest = tail;
            }
        }
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_positions() {
        assert_eq!(
            strip_position(
                "did not find expected key at line 4 column 2, while parsing a block mapping at line 1 column 1"
            ),
            "did not find expected key, while parsing a block mapping"
        );
        assert_eq!(strip_position("no position here"), "no position here");
        assert_eq!(strip_position("at line x"), "at line x");
    }
}
