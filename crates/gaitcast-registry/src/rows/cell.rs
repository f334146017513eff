//! The values on their way into and out of a file ([`Cell`], [`OwnedCell`]) and the traits a
//! row struct is written and read through ([`Cells`], [`Row`], [`FromCell`]).

use super::Kind;
use super::file::{RowReader, RowWriter};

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
    Option<i64> => Int(|v| v),
    f32 => Float(|v| Some(f64::from(v))),
    f64 => Float(Some),
    Option<f64> => Float(|v| v),
    bool => Bool(Some),
    Option<bool> => Bool(|v| v),
);

/// One value, owned: what [`cells`](super::cells) returns.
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
    Option<i64>: Cell::Int(v) => Some(v),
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
    Option<i64> => Clone::clone,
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
