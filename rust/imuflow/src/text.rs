//! Decimal text of sample tables: the rows of imuflow's CSV result files.
//!
//! Every value is written in the shortest form that reads back to the same double (V. Zverovich's
//! Żmij, after R. Giulietti's Schubfach, "The Schubfach way to render doubles", 2020, through the
//! `zmij` crate: the digits of Ryū in about half its time), so a CSV result file is lossless:
//! `0.1`, `1e-300`, `1e+300`, `NaN`, `inf`. Rows are cut into blocks formatted on the
//! core's thread pool and joined in order, so the text is the same for any thread count.
//!
//! Reading is checked here too: [`first_infinite`] finds the cell that makes a table read from a
//! file unusable (an infinity; NaN is a missing value), so every reader refuses it alike.

use crate::batch::{num_threads, pool};
use crate::error::{Error, Result};
use rayon::prelude::*;

/// Rows per block formatted by one thread.
const BLOCK: usize = 4096;

/// The CSV text of a row-major table of `columns` values per row: values separated by `,`, each
/// row ended by `\n`.
///
/// ```
/// let text = imuflow::text::csv_rows(&[0.1, 1.0, f64::NAN, -2.5e-300], 2).unwrap();
/// assert_eq!(String::from_utf8(text).unwrap(), "0.1,1.0\nNaN,-2.5e-300\n");
/// ```
pub fn csv_rows(table: &[f64], columns: usize) -> Result<Vec<u8>> {
    check_rows(table, columns)?;
    let block = BLOCK * columns;
    if table.len() <= block || num_threads() == 1 {
        let mut out = Vec::with_capacity(table.len() * 20);
        format_block(table, columns, &mut out);
        return Ok(out);
    }
    let parts: Vec<Vec<u8>> = pool().install(|| {
        table
            .par_chunks(block)
            .map(|rows| {
                let mut out = Vec::with_capacity(rows.len() * 20);
                format_block(rows, columns, &mut out);
                out
            })
            .collect()
    });
    Ok(parts.concat())
}

/// The first infinite cell, `(row, column)` in row-major order, of a table of `columns` values
/// per row read from a file; `None` when every value is finite or NaN (NaN marks a missing value).
///
/// ```
/// let t = [0.0, f64::NAN, 1.0, 2.0, f64::NEG_INFINITY, 3.0];
/// assert_eq!(imuflow::text::first_infinite(&t, 3).unwrap(), Some((1, 1)));
/// assert_eq!(imuflow::text::first_infinite(&t[..3], 3).unwrap(), None);
/// ```
pub fn first_infinite(table: &[f64], columns: usize) -> Result<Option<(usize, usize)>> {
    check_rows(table, columns)?;
    Ok(table.iter().position(|v| v.is_infinite()).map(|i| (i / columns, i % columns)))
}

fn check_rows(table: &[f64], columns: usize) -> Result<()> {
    if columns == 0 {
        return Err(Error::Value { arg: "table", msg: "at least one column expected, got 0".into() });
    }
    if !table.len().is_multiple_of(columns) {
        return Err(Error::Value {
            arg: "table",
            msg: format!("whole rows of {columns} values expected, got {} values", table.len()),
        });
    }
    Ok(())
}

fn format_block(rows: &[f64], columns: usize, out: &mut Vec<u8>) {
    let mut buf = zmij::Buffer::new();
    for row in rows.chunks_exact(columns) {
        for (k, &v) in row.iter().enumerate() {
            if k > 0 {
                out.push(b',');
            }
            out.extend_from_slice(buf.format(v).as_bytes());
        }
        out.push(b'\n');
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_read_back_bit_for_bit() {
        let mut x = 0x1234_5678_9abc_def0_u64;
        let mut table = vec![0.0, -0.0, f64::MIN_POSITIVE, f64::MAX, 5e-324, 1.0 / 3.0, f64::INFINITY];
        for _ in 0..20_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = f64::from_bits(x);
            table.push(if v.is_nan() { 0.5 } else { v });
        }
        table.truncate(table.len() / 3 * 3);
        let text = String::from_utf8(csv_rows(&table, 3).unwrap()).unwrap();
        let back: Vec<f64> = text.lines().flat_map(|l| l.split(',')).map(|c| c.parse().unwrap()).collect();
        assert_eq!(back.len(), table.len());
        for (a, b) in table.iter().zip(&back) {
            assert_eq!(a.to_bits(), b.to_bits(), "{a} → {b}");
        }
    }

    #[test]
    fn blocks_join_in_order_and_shapes_are_checked() {
        let table: Vec<f64> = (0..3 * (2 * BLOCK + 17)).map(|i| i as f64 * 0.25).collect();
        let one = {
            let mut out = Vec::new();
            format_block(&table, 3, &mut out);
            out
        };
        assert_eq!(csv_rows(&table, 3).unwrap(), one);
        assert!(csv_rows(&table[..5], 3).is_err());
        assert!(csv_rows(&table, 0).is_err());
        assert_eq!(csv_rows(&[], 4).unwrap(), b"");
        // Python's float repr writes its exponents the same way.
        assert_eq!(csv_rows(&[1e21, -1e-7, 1e16, 123456.0], 4).unwrap(), b"1e+21,-1e-7,1e+16,123456.0\n");
    }

    #[test]
    fn the_first_infinity_is_found_and_nan_is_missing_data() {
        let mut table = vec![0.5; 3 * 1000];
        table[7] = f64::NAN;
        assert_eq!(first_infinite(&table, 3).unwrap(), None);
        table[3 * 600 + 2] = f64::INFINITY;
        table[3 * 900] = f64::NEG_INFINITY;
        assert_eq!(first_infinite(&table, 3).unwrap(), Some((600, 2)));
        assert_eq!(first_infinite(&[f64::MAX, -f64::MAX], 2).unwrap(), None);
        assert_eq!(first_infinite(&[], 3).unwrap(), None);
        assert!(first_infinite(&table[..4], 3).is_err());
        assert!(first_infinite(&table, 0).is_err());
    }
}
