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
//!
//! The rooms: this module the contract's vocabulary ([`ColumnType`], [`Column`], [`Kind`],
//! [`KINDS`]); `cell` the values and the traits a row is written and read through ([`Cell`],
//! [`Cells`], [`Row`]); `file` the one writer and the one reader ([`write_file`],
//! [`read_file`]); one module per family of kinds, each with its kinds and row structs: `metrics`
//! (metrics, confusion), `predictions`, `training` (train log, fits, selection),
//! `self_labelling` (days, pseudo-labels) and `suit` (a suit evaluation's steps and switches).

use arrow::datatypes::DataType;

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

/// One Parquet file kind: its view name (and file stem), the folder of the registry whose
/// subfolders hold its files, and its columns.
#[derive(Debug, PartialEq, Eq)]
pub struct Kind {
    /// The view's name; the file is `<name>.parquet`.
    pub name: &'static str,
    /// The folder under the registry root whose complete subfolders hold the files
    /// ([`gaitcast_layout::RegistryLayout::RUNS_DIR`] or
    /// [`gaitcast_layout::RegistryLayout::SUIT_EVALS_DIR`]).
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

        impl $crate::rows::Cells for $name {
            fn put(&self, out: &mut $crate::rows::RowWriter) {
                $($crate::rows::Cells::put(&self.$field, out);)*
            }
            fn get(cells: &mut $crate::rows::RowReader<'_>) -> Option<Self> {
                Some(Self {
                    $($field: $crate::rows::Cells::get(cells)?,)*
                })
            }
        }

        $(impl $crate::rows::Row for $name {
            const KIND: &'static $crate::rows::Kind = &$kind;
        })?
    };
}

mod cell;
mod file;
mod metrics;
mod predictions;
mod self_labelling;
mod suit;
#[cfg(test)]
mod tests;
mod training;

pub use cell::{Cell, Cells, FromCell, OwnedCell, Row};
pub use file::{ReadRow, RowReader, RowWriter, RowsError, cells, read_file, schema, write_file};
pub use metrics::{CONFUSION, ConfusionRow, METRICS, MetricRow};
pub use predictions::{PREDICTIONS, PredictionRow};
pub use self_labelling::{DAYS, DayRow, PSEUDO_LABELS, PseudoLabelRow};
pub use suit::{SUIT_STEPS, SUIT_SWITCHES, SuitKey, SuitStepRow, SuitSwitchRow};
pub use training::{FITS, FitRow, SELECTION, SelectionRow, TRAIN_LOG, TrainLogRow};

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
