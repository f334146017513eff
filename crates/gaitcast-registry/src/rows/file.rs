//! The one writer of a kind's files ([`write_file`]) and the one reader ([`read_file`]): one
//! Arrow builder per column, filled row by row in the contract's order, and the cells of a
//! file read back by column name.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BooleanArray, BooleanBuilder, Float32Array, Float32Builder, Float64Array,
    Float64Builder, Int8Array, Int8Builder, Int32Array, Int32Builder, Int64Array, Int64Builder,
    RecordBatch, StringArray, StringBuilder,
};
use arrow::datatypes::{Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

use super::ColumnType::{self, Bool, F32, F64, I8, I32, I64, Text};
use super::Kind;
use super::cell::{Cell, FromCell, OwnedCell, Row};

/// A file that could not be written or read under the contract.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct RowsError {
    /// The Parquet file.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

enum Builder {
    Text(StringBuilder),
    I8(Int8Builder),
    I32(Int32Builder),
    I64(Int64Builder),
    F32(Float32Builder),
    F64(Float64Builder),
    Bool(BooleanBuilder),
}

impl Builder {
    fn new(ty: ColumnType, rows: usize) -> Self {
        match ty {
            Text => Self::Text(StringBuilder::with_capacity(rows, rows * 8)),
            I8 => Self::I8(Int8Builder::with_capacity(rows)),
            I32 => Self::I32(Int32Builder::with_capacity(rows)),
            I64 => Self::I64(Int64Builder::with_capacity(rows)),
            F32 => Self::F32(Float32Builder::with_capacity(rows)),
            F64 => Self::F64(Float64Builder::with_capacity(rows)),
            Bool => Self::Bool(BooleanBuilder::with_capacity(rows)),
        }
    }

    /// Appends `cell`; `false` when its type does not fit the column.
    fn append(&mut self, cell: Cell<'_>) -> bool {
        match (self, cell) {
            (Self::Text(b), Cell::Text(v)) => b.append_option(v),
            (Self::I8(b), Cell::Int(v)) => match v.map(i8::try_from).transpose() {
                Ok(v) => b.append_option(v),
                Err(_) => return false,
            },
            (Self::I32(b), Cell::Int(v)) => match v.map(i32::try_from).transpose() {
                Ok(v) => b.append_option(v),
                Err(_) => return false,
            },
            (Self::I64(b), Cell::Int(v)) => b.append_option(v),
            (Self::F32(b), Cell::Float(v)) => b.append_option(v.map(|v| v as f32)),
            (Self::F64(b), Cell::Float(v)) => b.append_option(v),
            (Self::Bool(b), Cell::Bool(v)) => b.append_option(v),
            _ => return false,
        }
        true
    }

    fn finish(self) -> ArrayRef {
        match self {
            Self::Text(mut b) => Arc::new(b.finish()),
            Self::I8(mut b) => Arc::new(b.finish()),
            Self::I32(mut b) => Arc::new(b.finish()),
            Self::I64(mut b) => Arc::new(b.finish()),
            Self::F32(mut b) => Arc::new(b.finish()),
            Self::F64(mut b) => Arc::new(b.finish()),
            Self::Bool(mut b) => Arc::new(b.finish()),
        }
    }
}

/// Where a row puts its cells: one column builder per column of the kind, filled in order.
pub struct RowWriter {
    kind: &'static Kind,
    builders: Vec<Builder>,
    next: usize,
    rows: usize,
    error: Option<String>,
    /// When set, cells are kept here instead of being appended (see [`cells`]).
    captured: Option<Vec<OwnedCell>>,
}

impl RowWriter {
    fn new(kind: &'static Kind, rows: usize) -> Self {
        Self {
            kind,
            builders: kind
                .columns
                .iter()
                .map(|column| Builder::new(column.ty, rows))
                .collect(),
            next: 0,
            rows: 0,
            error: None,
            captured: None,
        }
    }

    /// Puts the next column's value.
    pub fn put<'a>(&mut self, cell: impl Into<Cell<'a>>) {
        let cell = cell.into();
        if let Some(captured) = &mut self.captured {
            captured.push(cell.into());
            return;
        }
        let index = self.next;
        self.next += 1;
        if self.error.is_some() {
            return;
        }
        let Some(column) = self.kind.columns.get(index) else {
            self.error = Some(format!(
                "row {} has more cells than the {} columns of {}",
                self.rows,
                self.kind.columns.len(),
                self.kind.name
            ));
            return;
        };
        let null = matches!(
            cell,
            Cell::Text(None) | Cell::Int(None) | Cell::Float(None) | Cell::Bool(None)
        );
        if null && !column.nullable {
            self.error = Some(format!(
                "row {}: column {} may not be NULL",
                self.rows, column.name
            ));
        } else if !self.builders[index].append(cell) {
            self.error = Some(format!(
                "row {}: column {} ({}) cannot hold {cell:?}",
                self.rows,
                column.name,
                column.ty.sql()
            ));
        }
    }

    fn end_row(&mut self) {
        if self.error.is_none() && self.next != self.kind.columns.len() {
            self.error = Some(format!(
                "row {} has {} cells for the {} columns of {}",
                self.rows,
                self.next,
                self.kind.columns.len(),
                self.kind.name
            ));
        }
        self.next = 0;
        self.rows += 1;
    }
}

/// The cells a file of kind `R::KIND` holds for `row` (with `shared` first), in column order,
/// as the writer would append them: what a reader of the file (a view) must give back.
pub fn cells<R: Row>(shared: &[&str], row: &R) -> Vec<OwnedCell> {
    let mut out = RowWriter::new(R::KIND, 0);
    out.captured = Some(Vec::new());
    for value in shared {
        out.put(*value);
    }
    row.put(&mut out);
    out.captured.unwrap_or_default()
}

/// The schema of a kind's files.
pub fn schema(kind: &Kind) -> Schema {
    Schema::new(
        kind.columns
            .iter()
            .map(|column| Field::new(column.name, column.ty.arrow(), column.nullable))
            .collect::<Vec<_>>(),
    )
}

/// Writes `rows` as `path`, a Parquet file of kind `R::KIND`, with `shared` as the value of its
/// leading shared columns in every row. The file is created in place: it belongs in a folder
/// that is committed whole (see `gaitcast_layout::fs::commit_dir`).
pub fn write_file<R: Row>(path: &Path, shared: &[&str], rows: &[R]) -> Result<(), RowsError> {
    let kind = R::KIND;
    let fail = |message: String| RowsError {
        path: path.to_path_buf(),
        message,
    };
    if shared.len() != kind.shared {
        return Err(fail(format!(
            "{} has {} shared columns, {} values were given",
            kind.name,
            kind.shared,
            shared.len()
        )));
    }
    let mut out = RowWriter::new(kind, rows.len());
    for row in rows {
        for value in shared {
            out.put(*value);
        }
        row.put(&mut out);
        out.end_row();
    }
    if let Some(message) = out.error {
        return Err(fail(message));
    }
    let schema = Arc::new(schema(kind));
    let arrays = out.builders.into_iter().map(Builder::finish).collect();
    let batch = RecordBatch::try_new(schema.clone(), arrays).map_err(|e| fail(e.to_string()))?;
    let file = std::fs::File::create(path).map_err(|e| fail(e.to_string()))?;
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .build();
    let mut writer =
        ArrowWriter::try_new(file, schema, Some(props)).map_err(|e| fail(e.to_string()))?;
    writer.write(&batch).map_err(|e| fail(e.to_string()))?;
    writer.close().map_err(|e| fail(e.to_string()))?;
    Ok(())
}

/// The cells of one row of a file being read, handed out in column order.
pub struct RowReader<'a> {
    kind: &'static Kind,
    arrays: &'a [Option<ArrayRef>],
    row: usize,
    next: usize,
}

impl RowReader<'_> {
    /// The next column's value as `T`; `None` when it has another type, or is NULL where `T`
    /// is not an `Option`.
    pub fn get<T: FromCell>(&mut self) -> Option<T> {
        let index = self.next;
        self.next += 1;
        let column = self.kind.columns.get(index)?;
        let cell = match &self.arrays[index] {
            // A column the file does not have (written before it existed) reads as NULL.
            None => null_of(column.ty),
            Some(array) => cell_at(array.as_ref(), column.ty, self.row)?,
        };
        T::from_cell(cell)
    }
}

fn null_of(ty: ColumnType) -> Cell<'static> {
    match ty {
        Text => Cell::Text(None),
        I8 | I32 | I64 => Cell::Int(None),
        F32 | F64 => Cell::Float(None),
        Bool => Cell::Bool(None),
    }
}

fn cell_at(array: &dyn Array, ty: ColumnType, row: usize) -> Option<Cell<'_>> {
    if array.is_null(row) {
        return Some(null_of(ty));
    }
    let any = array.as_any();
    Some(match ty {
        Text => Cell::Text(Some(any.downcast_ref::<StringArray>()?.value(row))),
        I8 => Cell::Int(Some(i64::from(any.downcast_ref::<Int8Array>()?.value(row)))),
        I32 => Cell::Int(Some(i64::from(
            any.downcast_ref::<Int32Array>()?.value(row),
        ))),
        I64 => Cell::Int(Some(any.downcast_ref::<Int64Array>()?.value(row))),
        F32 => Cell::Float(Some(f64::from(
            any.downcast_ref::<Float32Array>()?.value(row),
        ))),
        F64 => Cell::Float(Some(any.downcast_ref::<Float64Array>()?.value(row))),
        Bool => Cell::Bool(Some(any.downcast_ref::<BooleanArray>()?.value(row))),
    })
}

/// One row read back: the values of the shared columns, and the row.
pub type ReadRow<R> = (Vec<String>, R);

/// Reads a file of kind `R::KIND` back into rows. Columns are found by name (a column the
/// file lacks reads as NULL); a column of another type than the contract's is an error.
pub fn read_file<R: Row>(path: &Path) -> Result<Vec<ReadRow<R>>, RowsError> {
    let kind = R::KIND;
    let fail = |message: String| RowsError {
        path: path.to_path_buf(),
        message,
    };
    let file = std::fs::File::open(path).map_err(|e| fail(e.to_string()))?;
    let reader = ParquetRecordBatchReaderBuilder::try_new(file)
        .and_then(|builder| builder.build())
        .map_err(|e| fail(e.to_string()))?;
    let mut out = Vec::new();
    for batch in reader {
        let batch = batch.map_err(|e| fail(e.to_string()))?;
        let mut arrays = Vec::with_capacity(kind.columns.len());
        for column in kind.columns {
            let array = batch.column_by_name(column.name).cloned();
            if let Some(array) = &array
                && array.data_type() != &column.ty.arrow()
            {
                return Err(fail(format!(
                    "column {} is {}, the contract says {}",
                    column.name,
                    array.data_type(),
                    column.ty.arrow()
                )));
            }
            arrays.push(array);
        }
        for row in 0..batch.num_rows() {
            let mut cells = RowReader {
                kind,
                arrays: &arrays,
                row,
                next: 0,
            };
            let mut shared = Vec::with_capacity(kind.shared);
            for _ in 0..kind.shared {
                shared.push(cells.get::<String>().ok_or_else(|| {
                    fail(format!("row {row}: a shared column is NULL or not text"))
                })?);
            }
            let value = R::get(&mut cells)
                .ok_or_else(|| fail(format!("row {row} does not read as a {}", kind.name)))?;
            out.push((shared, value));
        }
    }
    Ok(out)
}
