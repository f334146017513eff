//! The Parquet column contract, written once: for every file kind a run folder or a suit
//! evaluation folder holds, the row struct, its columns (name, type, nullability), the one
//! writer of its files and the one reader.
//!
//! The runner writes its results through [`write_file`]; the registry's views take their names,
//! folders and (for a kind with no file yet) their typed empty columns from [`KINDS`]; tests read
//! files back through [`read_file`]. So a column added here reaches the writer, the view and the
//! round-trip test at once, and a writer cannot drift from the views.
//!
//! A file's first [`Kind::shared`] columns are text that every row of the file repeats (the run
//! id, and for some kinds the experiment and model names; a suit evaluation's id): the writer
//! passes them once, and a row struct holds only what varies. A row's remaining columns are
//! written and read in the order of [`Kind::columns`] by [`Row::write`] and [`Row::read`]; a cell
//! of the wrong type, a NULL in a column that allows none, or a row with too few or too many
//! cells is an error naming the column, never a silently shifted file.
//!
//! The types are the files' contract with registries already on disk: `TEXT` is Arrow `Utf8`
//! (DuckDB `VARCHAR`), the integers are `Int8` / `Int32` / `Int64` (`TINYINT` / `INTEGER` /
//! `BIGINT`), the floats `Float32` / `Float64` (`FLOAT` / `DOUBLE`), compressed with Snappy, one
//! record batch per file.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, BooleanArray, BooleanBuilder, Float32Array, Float32Builder, Float64Array,
    Float64Builder, Int8Array, Int8Builder, Int32Array, Int32Builder, Int64Array, Int64Builder,
    RecordBatch, StringArray, StringBuilder,
};
use arrow::datatypes::{DataType, Field, Schema};
use gaitcast_layout::RegistryLayout;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;

/// A column's type: the Arrow type a file stores and the SQL type a view casts to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ColumnType {
    /// Arrow `Utf8`, SQL `VARCHAR`.
    Text,
    /// Arrow `Int8`, SQL `TINYINT`.
    I8,
    /// Arrow `Int32`, SQL `INTEGER`.
    I32,
    /// Arrow `Int64`, SQL `BIGINT`.
    I64,
    /// Arrow `Float32`, SQL `FLOAT`.
    F32,
    /// Arrow `Float64`, SQL `DOUBLE`.
    F64,
    /// Arrow `Boolean`, SQL `BOOLEAN`.
    Bool,
}

impl ColumnType {
    /// The Arrow type written to the file.
    pub fn arrow(self) -> DataType {
        match self {
            Self::Text => DataType::Utf8,
            Self::I8 => DataType::Int8,
            Self::I32 => DataType::Int32,
            Self::I64 => DataType::Int64,
            Self::F32 => DataType::Float32,
            Self::F64 => DataType::Float64,
            Self::Bool => DataType::Boolean,
        }
    }

    /// The DuckDB type the file's column reads as.
    pub fn sql(self) -> &'static str {
        match self {
            Self::Text => "VARCHAR",
            Self::I8 => "TINYINT",
            Self::I32 => "INTEGER",
            Self::I64 => "BIGINT",
            Self::F32 => "FLOAT",
            Self::F64 => "DOUBLE",
            Self::Bool => "BOOLEAN",
        }
    }
}

/// One column of a file kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Column {
    /// The column's name in the file and in the view.
    pub name: &'static str,
    /// Its type.
    pub ty: ColumnType,
    /// Whether it may hold NULL (the Parquet field is `OPTIONAL` rather than `REQUIRED`).
    pub nullable: bool,
}

const fn req(name: &'static str, ty: ColumnType) -> Column {
    Column {
        name,
        ty,
        nullable: false,
    }
}

const fn opt(name: &'static str, ty: ColumnType) -> Column {
    Column {
        name,
        ty,
        nullable: true,
    }
}

use ColumnType::{Bool, F32, F64, I8, I32, I64, Text};

/// One Parquet file kind: its view name (and file stem), the folder of the registry whose
/// subfolders hold its files, and its columns.
#[derive(Debug, PartialEq, Eq)]
pub struct Kind {
    /// The view's name; the file is `<name>.parquet`.
    pub name: &'static str,
    /// The folder under the registry root whose complete subfolders hold the files
    /// ([`RegistryLayout::RUNS_DIR`] or [`RegistryLayout::SUIT_EVALS_DIR`]).
    pub dir: &'static str,
    /// How many leading columns hold text shared by every row of a file (given to
    /// [`write_file`] once, not by the row).
    pub shared: usize,
    /// Every column, in file order.
    pub columns: &'static [Column],
}

impl Kind {
    /// The file's name inside its folder.
    pub fn file_name(&self) -> String {
        format!("{}.parquet", self.name)
    }

    /// The column names, in file order.
    pub fn column_names(&self) -> Vec<&'static str> {
        self.columns.iter().map(|column| column.name).collect()
    }
}

/// `metrics.parquet`: one metric value per (dataset, user), offset, metric and class.
pub const METRICS: Kind = Kind {
    name: "metrics",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("dataset", Text),
        req("user", Text),
        req("offset", I32),
        req("metric", Text),
        req("class", Text),
        opt("value", F64),
        req("n", I64),
        opt("n_classes", I32),
    ],
};

/// `predictions.parquet`: the stored probabilities per step and offset.
pub const PREDICTIONS: Kind = Kind {
    name: "predictions",
    dir: RegistryLayout::RUNS_DIR,
    shared: 1,
    columns: &[
        req("run_id", Text),
        req("dataset", Text),
        req("user", Text),
        req("sequence", Text),
        req("t", I32),
        req("offset", I32),
        req("p_sa", F32),
        req("p_lg", F32),
        req("p_sd", F32),
        req("label", I8),
    ],
};

/// `confusion.parquet`: the cells of the confusion matrices.
pub const CONFUSION: Kind = Kind {
    name: "confusion",
    dir: RegistryLayout::RUNS_DIR,
    shared: 1,
    columns: &[
        req("run_id", Text),
        req("dataset", Text),
        req("user", Text),
        req("offset", I32),
        req("truth", Text),
        req("predicted", Text),
        req("count", I64),
    ],
};

/// `train_log.parquet`: one row per training epoch.
pub const TRAIN_LOG: Kind = Kind {
    name: "train_log",
    dir: RegistryLayout::RUNS_DIR,
    shared: 1,
    columns: &[
        req("run_id", Text),
        req("epoch", I32),
        req("train_loss", F64),
        opt("val_loss", F64),
        opt("val_auroc", F64),
        req("seconds", F64),
    ],
};

/// `days.parquet`: one row per day of a self-labelling run: what the day trained on and how it
/// scored.
pub const DAYS: Kind = Kind {
    name: "days",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("user", Text),
        req("arm", Text),
        req("ordering", I32),
        req("day", I32),
        req("added_sequences", I32),
        opt("pseudo_label_accuracy", F64),
        opt("pseudo_label_coverage", F64),
        opt("auroc", F64),
        req("n", I64),
        opt("n_classes", I32),
        opt("delta", I32),
        opt("pseudo_label_without_truth", F64),
        opt("sequences", Text),
    ],
};

/// `pseudo_labels.parquet`: per day of a self-labelling run, the labels it added against the
/// truth, one row per (truth, label) cell.
pub const PSEUDO_LABELS: Kind = Kind {
    name: "pseudo_labels",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("user", Text),
        req("arm", Text),
        req("ordering", I32),
        req("day", I32),
        req("truth", Text),
        req("label", Text),
        req("count", I64),
    ],
};

/// `selection.parquet`: a run that chose its recipe inside the training users (`select:`): one
/// row per candidate, inner fold and inner test user, with that user's macro AUROC at k.
pub const SELECTION: Kind = Kind {
    name: "selection",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("candidate", I32),
        req("recipe", Text),
        req("inner_fold", I32),
        req("user", Text),
        opt("auroc", F64),
        req("chosen", Bool),
    ],
};

/// `fits.parquet`: one row per model a run trained (day 0 for cross-validation): whether it
/// learned.
pub const FITS: Kind = Kind {
    name: "fits",
    dir: RegistryLayout::RUNS_DIR,
    shared: 3,
    columns: &[
        req("run_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("day", I32),
        req("epochs_run", I32),
        opt("best_epoch", I32),
        opt("train_loss", F64),
        opt("chance_loss", F64),
        opt("val_loss", F64),
        opt("val_auroc", F64),
        req("val_sequences", I64),
        req("val_users", Text),
        req("validation", Text),
        req("learned", Bool),
        req("reasons", Text),
    ],
};

/// `suit_steps.parquet` (a suit evaluation): one row per step the suit pipeline classified.
pub const SUIT_STEPS: Kind = Kind {
    name: "suit_steps",
    dir: RegistryLayout::SUIT_EVALS_DIR,
    shared: 1,
    columns: &[
        req("eval_id", Text),
        req("model_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("sequence", Text),
        req("user", Text),
        req("leg", Text),
        req("t1", I64),
        req("t2", I64),
        req("t3", I64),
        req("detected_at", I64),
        req("detected_s", F64),
        req("class", Text),
        opt("truth", Text),
        opt("correct", Bool),
        req("p_sa", F32),
        req("p_lg", F32),
        req("p_sd", F32),
    ],
};

/// `suit_switches.parquet` (a suit evaluation): one row per ground-truth mode switch, with the
/// suit's latency in following it.
pub const SUIT_SWITCHES: Kind = Kind {
    name: "suit_switches",
    dir: RegistryLayout::SUIT_EVALS_DIR,
    shared: 1,
    columns: &[
        req("eval_id", Text),
        req("model_id", Text),
        req("experiment", Text),
        req("model", Text),
        req("sequence", Text),
        req("user", Text),
        req("sample", I64),
        req("time_s", F64),
        req("from", Text),
        req("to", Text),
        // Always set, but written as nullable since the first suit evaluations: kept so.
        opt("detected", Bool),
        opt("step_leg", Text),
        opt("latency_s", F64),
        opt("detection_latency_s", F64),
    ],
};

/// Every kind, in the order the registry writes its views: the eight of a run folder, then the
/// two of a suit evaluation folder.
pub const KINDS: [&Kind; 10] = [
    &METRICS,
    &PREDICTIONS,
    &CONFUSION,
    &TRAIN_LOG,
    &DAYS,
    &FITS,
    &PSEUDO_LABELS,
    &SELECTION,
    &SUIT_STEPS,
    &SUIT_SWITCHES,
];

/// A file that could not be written or read under the contract.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct RowsError {
    /// The Parquet file.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

/// One value on its way into or out of a file, borrowed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell<'a> {
    /// A text column's value.
    Text(Option<&'a str>),
    /// An integer column's value (any width).
    Int(Option<i64>),
    /// A float column's value (either width).
    Float(Option<f64>),
    /// A boolean column's value.
    Bool(Option<bool>),
}

macro_rules! cell_from {
    ($($ty:ty => $variant:ident($convert:expr)),* $(,)?) => {$(
        impl<'a> From<$ty> for Cell<'a> {
            fn from(value: $ty) -> Self {
                Cell::$variant($convert(value))
            }
        }
    )*};
}

cell_from!(
    &'a str => Text(Some),
    &'a String => Text(|v: &'a String| Some(v.as_str())),
    Option<&'a str> => Text(|v| v),
    i8 => Int(|v| Some(i64::from(v))),
    i32 => Int(|v| Some(i64::from(v))),
    i64 => Int(Some),
    Option<i32> => Int(|v: Option<i32>| v.map(i64::from)),
    f32 => Float(|v| Some(f64::from(v))),
    f64 => Float(Some),
    Option<f64> => Float(|v| v),
    bool => Bool(Some),
    Option<bool> => Bool(|v| v),
);

/// One value, owned: what [`cells`] returns.
#[derive(Clone, Debug, PartialEq)]
pub enum OwnedCell {
    /// A text column's value.
    Text(Option<String>),
    /// An integer column's value.
    Int(Option<i64>),
    /// A float column's value (an f32 column's widened exactly).
    Float(Option<f64>),
    /// A boolean column's value.
    Bool(Option<bool>),
}

impl From<Cell<'_>> for OwnedCell {
    fn from(cell: Cell<'_>) -> Self {
        match cell {
            Cell::Text(v) => Self::Text(v.map(str::to_owned)),
            Cell::Int(v) => Self::Int(v),
            Cell::Float(v) => Self::Float(v),
            Cell::Bool(v) => Self::Bool(v),
        }
    }
}

/// A value a row field can be read from, for [`RowReader::get`].
pub trait FromCell: Sized {
    /// The value, or `None` when the cell has another type or is NULL where the field is not
    /// optional.
    fn from_cell(cell: Cell<'_>) -> Option<Self>;
}

macro_rules! from_cell {
    ($($ty:ty: $pattern:pat => $value:expr),* $(,)?) => {$(
        impl FromCell for $ty {
            fn from_cell(cell: Cell<'_>) -> Option<Self> {
                match cell {
                    $pattern => $value,
                    #[allow(unreachable_patterns)]
                    _ => None,
                }
            }
        }
    )*};
}

from_cell!(
    String: Cell::Text(Some(v)) => Some(v.to_owned()),
    Option<String>: Cell::Text(v) => Some(v.map(str::to_owned)),
    i8: Cell::Int(Some(v)) => i8::try_from(v).ok(),
    i32: Cell::Int(Some(v)) => i32::try_from(v).ok(),
    i64: Cell::Int(Some(v)) => Some(v),
    Option<i32>: Cell::Int(v) => v.map(i32::try_from).transpose().ok(),
    // The file holds an f32 exactly; widening and narrowing back is lossless.
    f32: Cell::Float(Some(v)) => Some(v as f32),
    f64: Cell::Float(Some(v)) => Some(v),
    Option<f64>: Cell::Float(v) => Some(v),
    bool: Cell::Bool(Some(v)) => Some(v),
    Option<bool>: Cell::Bool(v) => Some(v),
);

/// A value that fills one or more consecutive columns: a field of a row struct, or a row.
pub trait Cells: Sized {
    /// Puts the value's cells, in column order.
    fn put(&self, out: &mut RowWriter);
    /// Reads the value back from its cells, in column order; `None` when a cell has another
    /// type or is NULL where the value is not optional.
    fn get(cells: &mut RowReader<'_>) -> Option<Self>;
}

/// A row struct of one file kind: its cells fill the columns after the shared ones.
pub trait Row: Cells {
    /// The kind whose columns the row fills.
    const KIND: &'static Kind;
}

macro_rules! scalar_cells {
    ($($ty:ty => $cell:expr),* $(,)?) => {$(
        impl Cells for $ty {
            fn put(&self, out: &mut RowWriter) {
                out.put($cell(self));
            }
            fn get(cells: &mut RowReader<'_>) -> Option<Self> {
                cells.get()
            }
        }
    )*};
}

scalar_cells!(
    String => String::as_str,
    Option<String> => Option::as_deref,
    i8 => Clone::clone,
    i32 => Clone::clone,
    i64 => Clone::clone,
    Option<i32> => Clone::clone,
    f32 => Clone::clone,
    f64 => Clone::clone,
    Option<f64> => Clone::clone,
    bool => Clone::clone,
    Option<bool> => Clone::clone,
);

/// Three probabilities (SA, LG, SD) in three columns.
impl Cells for [f32; 3] {
    fn put(&self, out: &mut RowWriter) {
        for p in self {
            out.put(*p);
        }
    }
    fn get(cells: &mut RowReader<'_>) -> Option<Self> {
        Some([cells.get()?, cells.get()?, cells.get()?])
    }
}

/// Declares a struct whose fields fill consecutive columns in declaration order (so the field
/// order is the column order, written and read alike), and with `in KIND` makes it the row
/// struct of that kind.
macro_rules! row_struct {
    (
        $(#[$meta:meta])*
        pub struct $name:ident $(in $kind:ident)? {
            $($(#[$field_meta:meta])* pub $field:ident: $ty:ty,)*
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name {
            $($(#[$field_meta])* pub $field: $ty,)*
        }

        impl Cells for $name {
            fn put(&self, out: &mut RowWriter) {
                $(Cells::put(&self.$field, out);)*
            }
            fn get(cells: &mut RowReader<'_>) -> Option<Self> {
                Some(Self {
                    $($field: Cells::get(cells)?,)*
                })
            }
        }

        $(impl Row for $name {
            const KIND: &'static Kind = &$kind;
        })?
    };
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

row_struct! {
    /// One metric value: per (dataset, user), offset, metric and class. File kind [`METRICS`],
    /// shared columns `run_id, experiment, model`.
    pub struct MetricRow in METRICS {
        /// The dataset the user belongs to (the experiment's, or its external test dataset).
        pub dataset: String,
        pub user: String,
        pub offset: i32,
        /// `auroc`, `auroc_repeat` (the estimate at k repeated for k + offset), `accuracy`.
        pub metric: String,
        /// `macro`, `SA`, `LG`, `SD`.
        pub class: String,
        /// `None`: no value can be computed (a macro AUROC over a scored set with one class).
        pub value: Option<f64>,
        pub n: i64,
        /// For AUROC rows: the classes averaged (a macro row over fewer than three classes says
        /// so; 1 for a per-class row; for a missing value, the classes present).
        pub n_classes: Option<i32>,
    }
}

row_struct! {
    /// One stored prediction: the probabilities of the target-window offset at step `t`. File kind
    /// [`PREDICTIONS`], shared column `run_id`.
    pub struct PredictionRow in PREDICTIONS {
        pub dataset: String,
        pub user: String,
        pub sequence: String,
        pub t: i32,
        pub offset: i32,
        /// SA, LG, SD (columns `p_sa, p_lg, p_sd`).
        pub p: [f32; 3],
        /// The label at `t + offset` (class index, −1 when there is none).
        pub label: i8,
    }
}

row_struct! {
    /// One cell of a confusion matrix. File kind [`CONFUSION`], shared column `run_id`.
    pub struct ConfusionRow in CONFUSION {
        pub dataset: String,
        pub user: String,
        pub offset: i32,
        pub truth: String,
        pub predicted: String,
        pub count: i64,
    }
}

row_struct! {
    /// One epoch of training. File kind [`TRAIN_LOG`], shared column `run_id`.
    pub struct TrainLogRow in TRAIN_LOG {
        pub epoch: i32,
        pub train_loss: f64,
        pub val_loss: Option<f64>,
        pub val_auroc: Option<f64>,
        pub seconds: f64,
    }
}

row_struct! {
    /// One day of a self-labelling run. File kind [`DAYS`], shared columns `run_id, experiment,
    /// model`.
    pub struct DayRow in DAYS {
        pub user: String,
        pub arm: String,
        pub ordering: i32,
        pub day: i32,
        /// New-user sequences in the training set that day.
        pub added_sequences: i32,
        /// Agreement of the labels added that day with the ground truth (None on day 0).
        pub pseudo_label_accuracy: Option<f64>,
        /// Fraction of the added samples that received a label.
        pub pseudo_label_coverage: Option<f64>,
        pub auroc: Option<f64>,
        pub n: i64,
        /// The classes the day's macro AUROC averaged (the classes present when it has none).
        pub n_classes: Option<i32>,
        /// The δ the arm labelled at (None for the ground-truth arm).
        pub delta: Option<i32>,
        /// Of the samples labelled for that day, the share without a walking label in the truth
        /// (standing, turning, …), which the ground-truth arm never trains on.
        pub pseudo_label_without_truth: Option<f64>,
        /// The day's test sequences, comma-separated.
        pub sequences: Option<String>,
    }
}

row_struct! {
    /// One cell of a day's added labels against the truth: `truth` and `label` are `SA`, `LG`,
    /// `SD`, or `none` (no walking label; no label given). File kind [`PSEUDO_LABELS`], shared
    /// columns `run_id, experiment, model`.
    pub struct PseudoLabelRow in PSEUDO_LABELS {
        pub user: String,
        pub arm: String,
        pub ordering: i32,
        pub day: i32,
        pub truth: String,
        pub label: String,
        pub count: i64,
    }
}

row_struct! {
    /// One inner score of a recipe selection: candidate `candidate` (its canonical recipe in
    /// `recipe`) trained on inner fold `inner_fold`'s training users and scored on its test
    /// user `user`; `chosen` marks every row of the candidate the run trained. File kind
    /// [`SELECTION`], shared columns `run_id, experiment, model`.
    pub struct SelectionRow in SELECTION {
        pub candidate: i32,
        pub recipe: String,
        pub inner_fold: i32,
        pub user: String,
        pub auroc: Option<f64>,
        pub chosen: bool,
    }
}

row_struct! {
    /// Whether a fitted model learned (see `gaitcast_models::FitCheck`): one row per model a run
    /// trained (`day` 0 for cross-validation, each day for self-labelling). File kind [`FITS`],
    /// shared columns `run_id, experiment, model`.
    pub struct FitRow in FITS {
        pub day: i32,
        pub epochs_run: i32,
        pub best_epoch: Option<i32>,
        /// The kept epoch's training loss.
        pub train_loss: Option<f64>,
        /// The loss of the best constant predictor on the training targets.
        pub chance_loss: Option<f64>,
        pub val_loss: Option<f64>,
        pub val_auroc: Option<f64>,
        pub val_sequences: i64,
        /// Comma-separated.
        pub val_users: String,
        /// The validation rule in words.
        pub validation: String,
        pub learned: bool,
        /// Why not, `; `-separated (empty when learned).
        pub reasons: String,
    }
}

row_struct! {
    /// Which model replayed which user's sequence: the columns a suit evaluation's two kinds open
    /// with after `eval_id`.
    pub struct SuitKey {
        pub model_id: String,
        pub experiment: String,
        pub model: String,
        pub sequence: String,
        pub user: String,
    }
}

row_struct! {
    /// One step the suit pipeline classified at its T2, with the ground truth over T1..T3. File
    /// kind [`SUIT_STEPS`], shared column `eval_id`.
    pub struct SuitStepRow in SUIT_STEPS {
        pub key: SuitKey,
        pub leg: String,
        pub t1: i64,
        pub t2: i64,
        pub t3: i64,
        pub detected_at: i64,
        pub detected_s: f64,
        pub class: String,
        /// `None` when the step's samples are excluded.
        pub truth: Option<String>,
        pub correct: Option<bool>,
        pub p_sa: f32,
        pub p_lg: f32,
        pub p_sd: f32,
    }
}

row_struct! {
    /// One ground-truth mode switch and how late the first step of the new mode was classified as
    /// such. File kind [`SUIT_SWITCHES`], shared column `eval_id`.
    pub struct SuitSwitchRow in SUIT_SWITCHES {
        pub key: SuitKey,
        pub sample: i64,
        pub time_s: f64,
        pub from: String,
        pub to: String,
        pub detected: bool,
        pub step_leg: Option<String>,
        pub latency_s: Option<f64>,
        pub detection_latency_s: Option<f64>,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_columns_are_required_text_in_the_writers_order() {
        let mut names: Vec<&str> = KINDS.iter().map(|kind| kind.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), KINDS.len(), "kind names are unique");
        for kind in KINDS {
            let shared = &kind.columns[..kind.shared];
            assert!(
                shared.iter().all(|c| c.ty == Text && !c.nullable),
                "{}",
                kind.name
            );
            let names: Vec<&str> = shared.iter().map(|c| c.name).collect();
            let expected: &[&str] = if kind.dir == RegistryLayout::RUNS_DIR {
                &["run_id", "experiment", "model"][..kind.shared]
            } else {
                &["eval_id"]
            };
            assert_eq!(names, expected, "{}", kind.name);
            let mut columns = kind.column_names();
            columns.sort_unstable();
            columns.dedup();
            assert_eq!(columns.len(), kind.columns.len(), "{}", kind.name);
        }
    }

    /// A train-log row that writes what it is told, to probe the writer's checks.
    #[derive(Debug, Clone, PartialEq)]
    struct Probe(Vec<Cell<'static>>);

    impl Cells for Probe {
        fn put(&self, out: &mut RowWriter) {
            for cell in &self.0 {
                out.put(*cell);
            }
        }
        fn get(_: &mut RowReader<'_>) -> Option<Self> {
            None
        }
    }

    impl Row for Probe {
        const KIND: &'static Kind = &TRAIN_LOG;
    }

    fn probe_error(cells: Vec<Cell<'static>>) -> String {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("train_log.parquet");
        let error = write_file(&path, &["r"], &[Probe(cells)]).expect_err("refused");
        assert!(!path.exists(), "nothing is written for a refused row");
        error.to_string()
    }

    #[test]
    fn the_writer_refuses_rows_that_break_the_contract() {
        let good = vec![
            Cell::Int(Some(0)),
            Cell::Float(Some(1.0)),
            Cell::Float(None),
            Cell::Float(None),
            Cell::Float(Some(2.0)),
        ];
        let dir = tempfile::tempdir().expect("tempdir");
        write_file(
            &dir.path().join("train_log.parquet"),
            &["r"],
            &[Probe(good.clone())],
        )
        .expect("a row that fits is written");

        let mut null_required = good.clone();
        null_required[1] = Cell::Float(None);
        assert!(probe_error(null_required).contains("train_loss may not be NULL"));

        let mut wrong_type = good.clone();
        wrong_type[0] = Cell::Text(Some("zero"));
        assert!(probe_error(wrong_type).contains("column epoch"));

        let mut overflow = good.clone();
        overflow[0] = Cell::Int(Some(i64::MAX));
        assert!(probe_error(overflow).contains("column epoch"));

        let short = good[..4].to_vec();
        assert!(probe_error(short).contains("5 cells for the 6 columns"));

        let mut long = good.clone();
        long.push(Cell::Int(Some(1)));
        assert!(probe_error(long).contains("more cells"));

        let error = write_file(&dir.path().join("x.parquet"), &[], &[Probe(good)])
            .expect_err("the run id is missing");
        assert!(error.to_string().contains("1 shared columns"), "{error}");
    }

    /// `metrics` as it was before `n_classes`.
    const OLD_METRICS: Kind = Kind {
        name: "metrics",
        dir: RegistryLayout::RUNS_DIR,
        shared: 3,
        columns: METRICS.columns.split_at(METRICS.columns.len() - 1).0,
    };

    #[derive(Debug)]
    struct OldMetric(MetricRow);

    impl Cells for OldMetric {
        fn put(&self, out: &mut RowWriter) {
            let row = &self.0;
            out.put(&row.dataset);
            out.put(&row.user);
            out.put(row.offset);
            out.put(&row.metric);
            out.put(&row.class);
            out.put(row.value);
            out.put(row.n);
        }
        fn get(_: &mut RowReader<'_>) -> Option<Self> {
            None
        }
    }

    impl Row for OldMetric {
        const KIND: &'static Kind = &OLD_METRICS;
    }

    #[test]
    fn a_file_written_before_a_column_existed_reads_it_as_null() {
        let row = MetricRow {
            dataset: "d".into(),
            user: "u".into(),
            offset: 1,
            metric: "auroc".into(),
            class: "macro".into(),
            value: Some(0.5),
            n: 3,
            n_classes: Some(3),
        };
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("metrics.parquet");
        write_file(&path, &["r", "e", "m"], &[OldMetric(row.clone())]).expect("write");
        let back = read_file::<MetricRow>(&path).expect("read");
        assert_eq!(
            back,
            vec![(
                vec!["r".to_owned(), "e".to_owned(), "m".to_owned()],
                MetricRow {
                    n_classes: None,
                    ..row
                }
            )]
        );
    }

    /// `confusion` with a 64-bit `offset`: a file the contract does not describe.
    const WIDE_OFFSET: Kind = Kind {
        name: "confusion",
        dir: RegistryLayout::RUNS_DIR,
        shared: 1,
        columns: &[req("run_id", Text), req("offset", I64)],
    };

    struct WideOffset;

    impl Cells for WideOffset {
        fn put(&self, out: &mut RowWriter) {
            out.put(5_i64);
        }
        fn get(_: &mut RowReader<'_>) -> Option<Self> {
            None
        }
    }

    impl Row for WideOffset {
        const KIND: &'static Kind = &WIDE_OFFSET;
    }

    #[test]
    fn a_file_of_another_shape_is_an_error_on_reading() {
        let dir = tempfile::tempdir().expect("tempdir");
        let wide = dir.path().join("wide.parquet");
        write_file(&wide, &["r"], &[WideOffset]).expect("write");
        let error = read_file::<ConfusionRow>(&wide).expect_err("offset is not INTEGER");
        assert!(
            error
                .to_string()
                .contains("column offset is Int64, the contract says Int32"),
            "{error}"
        );

        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("confusion.parquet");
        // A train log read as a confusion matrix: `run_id` fits, `offset` is missing (NULL in a
        // required column), so the rows do not read.
        let log = TrainLogRow {
            epoch: 0,
            train_loss: 1.0,
            val_loss: None,
            val_auroc: None,
            seconds: 1.0,
        };
        write_file(&path, &["r"], &[log]).expect("write");
        let error = read_file::<ConfusionRow>(&path).expect_err("not a confusion file");
        assert!(
            error.to_string().contains("does not read as a confusion"),
            "{error}"
        );
        let error = read_file::<MetricRow>(&path).expect_err("not a metrics file");
        assert!(error.to_string().contains("shared column"), "{error}");
    }
}
