//! A result as a table of named float64 columns, one row per direction,
//! interval or sample, read a block of rows at a time, and its CSV and NPY
//! forms.

use std::io::{self, Write};
use std::ops::Range;

use super::codec::{CodecError, FRAME_VALUES, StoredResult};
use super::error::RenderError;
use super::layout::Field;

/// Most decoded values a render holds at once (a table's block of rows, or
/// the activation columns of a block of directions).
pub(crate) const BLOCK_VALUES: usize = 1 << 20;

/// Blocks of at most `block` positions covering `range`, aligned to `block`.
pub fn blocks(range: Range<usize>, block: usize) -> impl Iterator<Item = Range<usize>> {
    let mut k = range.start;
    std::iter::from_fn(move || {
        (k < range.end).then(|| {
            let e = ((k / block + 1) * block).min(range.end);
            let r = k..e;
            k = e;
            r
        })
    })
}

/// Where a table column's values come from.
#[derive(Debug, Clone)]
enum Source {
    /// Value k is `field[start + k * stride]` of the stored array.
    Stored {
        field: Field,
        start: usize,
        stride: usize,
    },
    /// Values held in memory (results stored whole, samples).
    Values(Vec<f64>),
}

/// A result as a table: named columns of `rows` values each (one row per
/// direction or interval), read a block of rows at a time.
#[derive(Debug, Clone)]
pub struct Table {
    names: Vec<String>,
    sources: Vec<Source>,
    rows: usize,
}

impl Table {
    pub fn new(rows: usize) -> Self {
        Table {
            names: vec![],
            sources: vec![],
            rows,
        }
    }

    /// A table of columns held in memory (all of one length).
    pub fn from_columns(cols: Vec<(String, Vec<f64>)>) -> Self {
        let mut t = Table::new(cols.first().map_or(0, |c| c.1.len()));
        for (name, values) in cols {
            t.names.push(name);
            t.sources.push(Source::Values(values));
        }
        t
    }

    pub fn stored(&mut self, name: String, field: Field, start: usize, stride: usize) {
        self.names.push(name);
        self.sources.push(Source::Stored {
            field,
            start,
            stride,
        });
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Rows per block: [`BLOCK_VALUES`] values in all.
    fn block_rows(&self) -> usize {
        (BLOCK_VALUES / self.names.len().max(1)).clamp(1, FRAME_VALUES)
    }

    /// Rows `rows` of every column.
    fn block(&self, r: &StoredResult, rows: Range<usize>) -> Result<Vec<Vec<f64>>, CodecError> {
        self.sources
            .iter()
            .map(|s| match s {
                Source::Values(v) => Ok(v[rows.clone()].to_vec()),
                Source::Stored {
                    field,
                    start,
                    stride,
                } => {
                    if rows.is_empty() {
                        return Ok(vec![]);
                    }
                    let from = start + rows.start * stride;
                    let to = start + (rows.end - 1) * stride + 1;
                    let v = r.range(field, from..to)?;
                    Ok(v.into_iter().step_by(*stride).collect())
                }
            })
            .collect()
    }

    /// Calls `each` with every row, in order.
    fn for_each_row(
        &self,
        r: &StoredResult,
        mut each: impl FnMut(&[f64]) -> io::Result<()>,
    ) -> Result<(), RenderError> {
        let mut row = Vec::with_capacity(self.names.len());
        for b in blocks(0..self.rows, self.block_rows()) {
            let cols = self.block(r, b.clone())?;
            for i in 0..b.len() {
                row.clear();
                row.extend(cols.iter().map(|c| c[i]));
                each(&row)?;
            }
        }
        Ok(())
    }
}

/// CSV with a header row; NaN as an empty cell.
pub(crate) fn write_csv(t: &Table, r: &StoredResult, w: &mut dyn Write) -> Result<(), RenderError> {
    writeln!(w, "{}", t.names.join(","))?;
    t.for_each_row(r, |row| {
        for (i, &x) in row.iter().enumerate() {
            if i > 0 {
                w.write_all(b",")?;
            }
            if x.is_finite() {
                // Display for f64 is the shortest string that round-trips.
                write!(w, "{x}")?;
            }
        }
        w.write_all(b"\n")
    })
}

/// The NPY v1.0 header of the float64 table (rows, columns).
pub(crate) fn table_npy_header(t: &Table) -> Vec<u8> {
    npy_header("<f8", &format!("({}, {})", t.rows, t.names.len()))
}

/// NPY v1.0: a C-order float64 array of shape (rows, columns).
pub(crate) fn write_npy(t: &Table, r: &StoredResult, w: &mut dyn Write) -> Result<(), RenderError> {
    w.write_all(&table_npy_header(t))?;
    let mut buf = Vec::with_capacity(t.names.len() * 8);
    t.for_each_row(r, |row| {
        buf.clear();
        for x in row {
            buf.extend_from_slice(&x.to_le_bytes());
        }
        w.write_all(&buf)
    })
}

/// An NPY v1.0 header: magic, header dict (`descr`, C order, `shape`) padded
/// with spaces to a multiple of 64 bytes and ending in a newline; the data follows.
pub(crate) fn npy_header(descr: &str, shape: &str) -> Vec<u8> {
    let mut header = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}");
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len());
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out
}

/// An NPY file held in memory.
pub fn npy(descr: &str, shape: &str, data: &[u8]) -> Vec<u8> {
    let mut out = npy_header(descr, shape);
    out.extend_from_slice(data);
    out
}
