//! Query results as owned values, and their three renderings: an aligned text table, CSV and
//! JSON.
//!
//! DuckDB's results arrive as Arrow record batches; they are turned into [`Value`]s here so that
//! callers (the CLI, the report) never see DuckDB or Arrow types. Integers of every width become
//! [`Value::Int`], floats [`Value::Float`], text [`Value::Text`]; timestamps become RFC 3339
//! text in UTC, dates `YYYY-MM-DD`, and anything else (lists, structs, …) the text DuckDB's Arrow
//! formatter gives it.

use std::fmt::Write as _;

use arrow::array::{Array, AsArray};
use arrow::datatypes::{self as adt, DataType, TimeUnit};
use arrow::record_batch::RecordBatch;
use arrow::util::display::{ArrayFormatter, FormatOptions};
use serde::Serialize;

use gaitcast_layout::time;

/// One owned cell of a query result.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Value {
    /// SQL NULL.
    Null,
    /// A boolean.
    Bool(bool),
    /// An integer of any width that fits 64 bits.
    Int(i64),
    /// A floating-point number (also a decimal, or an integer too wide for 64 bits).
    Float(f64),
    /// Text, and the text form of every other type.
    Text(String),
}

impl Value {
    /// The value as a float, for integers and floats.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Self::Int(value) => Some(*value as f64),
            Self::Float(value) => Some(*value),
            _ => None,
        }
    }

    /// The value as an integer, for integers.
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Self::Int(value) => Some(*value),
            _ => None,
        }
    }

    /// The value as text, for text.
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Self::Text(text) => Some(text),
            _ => None,
        }
    }

    /// Whether the value is SQL NULL.
    pub fn is_null(&self) -> bool {
        matches!(self, Self::Null)
    }
}

/// The owned result of a query: column names in order, and rows of values.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct QueryResult {
    /// The column names, as DuckDB named them.
    pub columns: Vec<String>,
    /// The rows; every row has one value per column.
    pub rows: Vec<Vec<Value>>,
}

impl QueryResult {
    /// The index of a column by name.
    pub fn column(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|column| column == name)
    }

    /// An aligned text table: a header, a rule, one line per row; numbers right-aligned, text
    /// left-aligned, NULL shown as `NULL`, and a closing line with the row count.
    pub fn to_table(&self) -> String {
        let cells: Vec<Vec<String>> = self
            .rows
            .iter()
            .map(|row| row.iter().map(table_cell).collect())
            .collect();
        let numeric: Vec<bool> = (0..self.columns.len())
            .map(|index| {
                self.rows.iter().all(|row| {
                    matches!(
                        row.get(index),
                        Some(Value::Int(_) | Value::Float(_) | Value::Null)
                    )
                })
            })
            .collect();
        let widths: Vec<usize> = self
            .columns
            .iter()
            .enumerate()
            .map(|(index, name)| {
                cells
                    .iter()
                    .filter_map(|row| row.get(index))
                    .map(|cell| cell.chars().count())
                    .chain(std::iter::once(name.chars().count()))
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        let mut out = String::new();
        let line = |out: &mut String, row: &[String]| {
            let mut text = String::new();
            for (index, cell) in row.iter().enumerate() {
                if index > 0 {
                    text.push_str("  ");
                }
                let pad = widths[index].saturating_sub(cell.chars().count());
                if numeric[index] {
                    text.push_str(&" ".repeat(pad));
                    text.push_str(cell);
                } else {
                    text.push_str(cell);
                    text.push_str(&" ".repeat(pad));
                }
            }
            out.push_str(text.trim_end());
            out.push('\n');
        };
        line(&mut out, &self.columns);
        let rule: Vec<String> = widths.iter().map(|width| "-".repeat(*width)).collect();
        line(&mut out, &rule);
        for row in &cells {
            line(&mut out, row);
        }
        let count = self.rows.len();
        let _ = writeln!(out, "({count} row{})", if count == 1 { "" } else { "s" });
        out
    }

    /// CSV (RFC 4180): a header line, then one line per row; NULL is an empty field, floats are
    /// written with full precision, fields with commas, quotes or line breaks are quoted.
    pub fn to_csv(&self) -> String {
        let mut out = String::new();
        let header: Vec<String> = self.columns.iter().map(|name| csv_field(name)).collect();
        out.push_str(&header.join(","));
        out.push('\n');
        for row in &self.rows {
            let fields: Vec<String> = row
                .iter()
                .map(|value| match value {
                    Value::Null => String::new(),
                    Value::Bool(flag) => flag.to_string(),
                    Value::Int(number) => number.to_string(),
                    Value::Float(number) => full_float(*number),
                    Value::Text(text) => csv_field(text),
                })
                .collect();
            out.push_str(&fields.join(","));
            out.push('\n');
        }
        out
    }

    /// JSON: an array with one object per row, keys in column order; NULL (and NaN or infinite
    /// floats, which JSON cannot hold) are `null`.
    pub fn to_json(&self) -> String {
        let keys: Vec<String> = self.columns.iter().map(|name| json_string(name)).collect();
        let mut out = String::from("[");
        for (index, row) in self.rows.iter().enumerate() {
            out.push_str(if index == 0 { "\n  {" } else { ",\n  {" });
            for (column, value) in row.iter().enumerate() {
                if column > 0 {
                    out.push_str(", ");
                }
                out.push_str(keys.get(column).map_or("\"\"", String::as_str));
                out.push_str(": ");
                match value {
                    Value::Null => out.push_str("null"),
                    Value::Bool(flag) => out.push_str(if *flag { "true" } else { "false" }),
                    Value::Int(number) => out.push_str(&number.to_string()),
                    Value::Float(number) if number.is_finite() => {
                        out.push_str(&full_float(*number));
                    }
                    Value::Float(_) => out.push_str("null"),
                    Value::Text(text) => out.push_str(&json_string(text)),
                }
            }
            out.push('}');
        }
        out.push_str(if self.rows.is_empty() { "]\n" } else { "\n]\n" });
        out
    }

    /// Appends the rows of an Arrow batch; the batch's columns must be this result's columns.
    pub(crate) fn push_batch(&mut self, batch: &RecordBatch) {
        let columns: Vec<Vec<Value>> = batch
            .columns()
            .iter()
            .map(|array| column_values(array.as_ref()))
            .collect();
        for row in 0..batch.num_rows() {
            self.rows.push(
                columns
                    .iter()
                    .map(|column| column.get(row).cloned().unwrap_or(Value::Null))
                    .collect(),
            );
        }
    }
}

/// A float in its shortest round-trip form, always with a decimal point or exponent so that a
/// reader sees it is a float.
fn full_float(number: f64) -> String {
    let text = number.to_string();
    if number.is_finite() && !text.contains(['.', 'e', 'E']) {
        format!("{text}.0")
    } else {
        text
    }
}

/// A cell of the text table: short floats in full, long ones to six decimals (or in scientific
/// notation when tiny or huge), so that columns stay readable.
fn table_cell(value: &Value) -> String {
    match value {
        Value::Null => "NULL".to_owned(),
        Value::Bool(flag) => flag.to_string(),
        Value::Int(number) => number.to_string(),
        Value::Float(number) => {
            let short = number.to_string();
            if short.len() <= 10 || !number.is_finite() {
                short
            } else if number.abs() >= 1e-4 && number.abs() < 1e12 {
                let fixed = format!("{number:.6}");
                fixed.trim_end_matches('0').trim_end_matches('.').to_owned()
            } else {
                format!("{number:.4e}")
            }
        }
        Value::Text(text) => text.replace(['\n', '\r', '\t'], " "),
    }
}

fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_owned()
    }
}

fn json_string(text: &str) -> String {
    // Serialising a string cannot fail.
    serde_json::to_string(text).unwrap_or_else(|_| "\"\"".to_owned())
}

/// One Arrow column as owned values.
fn column_values(array: &dyn Array) -> Vec<Value> {
    let len = array.len();
    match array.data_type() {
        DataType::Null => vec![Value::Null; len],
        DataType::Boolean => {
            let values = array.as_boolean();
            each(array, |row| Value::Bool(values.value(row)))
        }
        DataType::Int8 => ints::<adt::Int8Type>(array),
        DataType::Int16 => ints::<adt::Int16Type>(array),
        DataType::Int32 => ints::<adt::Int32Type>(array),
        DataType::Int64 => ints::<adt::Int64Type>(array),
        DataType::UInt8 => ints::<adt::UInt8Type>(array),
        DataType::UInt16 => ints::<adt::UInt16Type>(array),
        DataType::UInt32 => ints::<adt::UInt32Type>(array),
        DataType::UInt64 => {
            let values = array.as_primitive::<adt::UInt64Type>();
            each(array, |row| {
                let value = values.value(row);
                i64::try_from(value).map_or(Value::Float(value as f64), Value::Int)
            })
        }
        DataType::Float32 => {
            let values = array.as_primitive::<adt::Float32Type>();
            // Through the f32's shortest text, so that 0.1f32 reads 0.1 rather than
            // 0.10000000149011612.
            each(array, |row| {
                let value = values.value(row);
                Value::Float(value.to_string().parse().unwrap_or(f64::from(value)))
            })
        }
        DataType::Float64 => {
            let values = array.as_primitive::<adt::Float64Type>();
            each(array, |row| Value::Float(values.value(row)))
        }
        DataType::Decimal128(_, scale) => {
            let values = array.as_primitive::<adt::Decimal128Type>();
            let scale = i32::from(*scale);
            each(array, |row| {
                let raw = values.value(row);
                match i64::try_from(raw) {
                    Ok(whole) if scale == 0 => Value::Int(whole),
                    _ => Value::Float(raw as f64 / 10f64.powi(scale)),
                }
            })
        }
        DataType::Utf8 => {
            let values = array.as_string::<i32>();
            each(array, |row| Value::Text(values.value(row).to_owned()))
        }
        DataType::LargeUtf8 => {
            let values = array.as_string::<i64>();
            each(array, |row| Value::Text(values.value(row).to_owned()))
        }
        DataType::Utf8View => {
            let values = array.as_string_view();
            each(array, |row| Value::Text(values.value(row).to_owned()))
        }
        DataType::Timestamp(unit, zone) => {
            let micros_per = |raw: i64| match unit {
                TimeUnit::Second => raw.saturating_mul(1_000_000),
                TimeUnit::Millisecond => raw.saturating_mul(1_000),
                TimeUnit::Microsecond => raw,
                TimeUnit::Nanosecond => raw.div_euclid(1_000),
            };
            let zoned = zone.is_some();
            let raw: Vec<Option<i64>> = match unit {
                TimeUnit::Second => timestamps::<adt::TimestampSecondType>(array),
                TimeUnit::Millisecond => timestamps::<adt::TimestampMillisecondType>(array),
                TimeUnit::Microsecond => timestamps::<adt::TimestampMicrosecondType>(array),
                TimeUnit::Nanosecond => timestamps::<adt::TimestampNanosecondType>(array),
            };
            raw.into_iter()
                .map(|value| match value {
                    None => Value::Null,
                    Some(raw) => Value::Text(time::format_micros(micros_per(raw), zoned)),
                })
                .collect()
        }
        DataType::Date32 => {
            let values = array.as_primitive::<adt::Date32Type>();
            each(array, |row| {
                Value::Text(time::format_date(i64::from(values.value(row))))
            })
        }
        _ => formatted(array),
    }
}

/// The values of `array`, NULL where it is null and `value(row)` elsewhere.
fn each(array: &dyn Array, value: impl Fn(usize) -> Value) -> Vec<Value> {
    (0..array.len())
        .map(|row| {
            if array.is_null(row) {
                Value::Null
            } else {
                value(row)
            }
        })
        .collect()
}

fn ints<T>(array: &dyn Array) -> Vec<Value>
where
    T: arrow::datatypes::ArrowPrimitiveType,
    T::Native: Into<i64>,
{
    let values = array.as_primitive::<T>();
    each(array, |row| Value::Int(values.value(row).into()))
}

fn timestamps<T: arrow::datatypes::ArrowTimestampType>(array: &dyn Array) -> Vec<Option<i64>> {
    array.as_primitive::<T>().iter().collect()
}

/// Any other type, through Arrow's own formatter.
fn formatted(array: &dyn Array) -> Vec<Value> {
    let options = FormatOptions::default();
    match ArrayFormatter::try_new(array, &options) {
        Ok(formatter) => (0..array.len())
            .map(|row| {
                if array.is_null(row) {
                    Value::Null
                } else {
                    Value::Text(formatter.value(row).to_string())
                }
            })
            .collect(),
        Err(error) => vec![Value::Text(format!("<{}: {error}>", array.data_type())); array.len()],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> QueryResult {
        QueryResult {
            columns: vec!["model".into(), "auroc".into(), "n".into(), "note".into()],
            rows: vec![
                vec![
                    Value::Text("tcn".into()),
                    Value::Float(0.9),
                    Value::Int(12),
                    Value::Null,
                ],
                vec![
                    Value::Text("rf".into()),
                    Value::Float(1.0),
                    Value::Int(3),
                    Value::Text("say \"hi\", twice".into()),
                ],
            ],
        }
    }

    #[test]
    fn csv_quotes_and_nulls() {
        assert_eq!(
            sample().to_csv(),
            "model,auroc,n,note\ntcn,0.9,12,\nrf,1.0,3,\"say \"\"hi\"\", twice\"\n"
        );
    }

    #[test]
    fn json_keeps_column_order() {
        let json = sample().to_json();
        let parsed: serde_json::Value = serde_json::from_str(&json).expect("valid JSON");
        assert_eq!(parsed[1]["note"], "say \"hi\", twice");
        assert_eq!(parsed[0]["note"], serde_json::Value::Null);
        assert_eq!(parsed[1]["auroc"], 1.0);
        let first = json.find("\"model\"").expect("model key");
        let last = json.find("\"note\"").expect("note key");
        assert!(first < last, "keys in column order: {json}");
        assert_eq!(QueryResult::default().to_json(), "[]\n");
    }

    #[test]
    fn table_aligns_numbers_right() {
        let table = sample().to_table();
        let lines: Vec<&str> = table.lines().collect();
        assert_eq!(lines[0], "model  auroc   n  note");
        assert_eq!(lines[1], "-----  -----  --  ---------------");
        assert_eq!(lines[2], "tcn      0.9  12  NULL");
        assert_eq!(lines[3], "rf         1   3  say \"hi\", twice");
        assert_eq!(lines[4], "(2 rows)");
    }

    #[test]
    fn long_floats_are_shortened_in_tables_only() {
        let value = Value::Float(2.0 / 3.0);
        assert_eq!(table_cell(&value), "0.666667");
        let result = QueryResult {
            columns: vec!["x".into()],
            rows: vec![vec![value]],
        };
        assert_eq!(result.to_csv(), "x\n0.6666666666666666\n");
    }
}
