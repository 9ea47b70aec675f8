//! The one loop behind every batch function: rows in, rows out, with broadcasting,
//! the NaN-row policy, error detection and an optional rayon path.
//!
//! Kernels are plain per-row functions that never fail. A kernel signals an invalid finite row
//! (zero norm, a non-rotation matrix) by returning a non-finite value; the loop then tells a NaN
//! input row (missing data: the output row becomes all-NaN), an infinite input (an error) and an
//! invalid finite row (the caller's error) apart. The happy path costs one `is_finite` per value.

use crate::error::{Error, Result};
use rayon::prelude::*;
use std::marker::PhantomData;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

/// One batch argument: `rows` rows of `width` values, flat; a single row broadcasts.
#[derive(Clone, Copy, Debug)]
pub struct Input<'a> {
    /// The argument's name, for error messages.
    pub name: &'static str,
    /// Row-major values.
    pub data: &'a [f64],
    /// Values per row.
    pub width: usize,
}

impl<'a> Input<'a> {
    /// An argument made of fixed-size rows.
    pub fn new<const K: usize>(name: &'static str, rows: &'a [[f64; K]]) -> Self {
        Input { name, data: rows.as_flattened(), width: K }
    }

    /// An argument of one value per row (angles, times).
    pub fn scalars(name: &'static str, values: &'a [f64]) -> Self {
        Input { name, data: values, width: 1 }
    }

    fn rows(&self) -> usize {
        self.data.len() / self.width
    }

    fn row(&self, i: usize) -> &'a [f64] {
        let i = if self.rows() == 1 { 0 } else { i };
        &self.data[i * self.width..(i + 1) * self.width]
    }
}

/// Row `i` of a broadcasting argument (a single row serves every index).
#[inline]
pub fn at<T: Copy>(rows: &[T], i: usize) -> T {
    rows[if rows.len() == 1 { 0 } else { i }]
}

/// Block `b` of `W` rows of a broadcasting argument, for the block kernels: its one row
/// repeated, or rows `b·W..(b + 1)·W`, a partial last block padded with `pad`.
#[inline(always)]
pub(crate) fn block_of<T: Copy, const W: usize>(rows: &[T], b: usize, pad: T) -> [T; W] {
    if rows.len() == 1 {
        [rows[0]; W]
    } else if let Some(r) = rows.get(b * W..b * W + W) {
        r.try_into().unwrap_or_else(|_| unreachable!())
    } else {
        std::array::from_fn(|r| rows.get(b * W + r).copied().unwrap_or(pad))
    }
}

/// The common length of broadcasting arguments: all equal, or 1.
pub fn common_len(inputs: &[Input<'_>]) -> Result<usize> {
    let mut n = 1;
    let mut first: Option<&Input> = None;
    for inp in inputs {
        let m = inp.rows();
        if m == 1 {
            continue;
        }
        match first {
            None => {
                n = m;
                first = Some(inp);
            }
            Some(f) if m != n => {
                return Err(Error::Length { args: (f.name, inp.name), got: (n, m) });
            }
            Some(_) => {}
        }
    }
    // An empty argument makes an empty batch, even beside a single row.
    if inputs.iter().any(|i| i.rows() == 0) {
        return Ok(0);
    }
    Ok(n)
}

/// Applies `kernel` to every row index in `0..n` (see the module docs for the error policy).
pub fn map_rows<const O: usize, K, E>(inputs: &[Input<'_>], kernel: K, invalid: E) -> Result<Vec<[f64; O]>>
where
    K: Fn(usize) -> [f64; O] + Sync + Copy,
    E: Fn(usize) -> Error,
{
    let n = common_len(inputs)?;
    // A broadcast row is checked once; the others block by block, right after the kernel read
    // them (still in cache), with a branch-free test that vectorises. The output is never
    // zero-filled first: filling it is the kernel's job, and a memset would cost as much.
    let single_bad = inputs.iter().any(|inp| inp.rows() == 1 && any_non_finite(inp.data));
    let many: Vec<(&[f64], usize)> =
        inputs.iter().filter(|inp| inp.rows() > 1).map(|inp| (inp.data, inp.width)).collect();
    let inputs_bad = |s: usize, e: usize| many.iter().any(|(d, w)| any_non_finite(&d[s * w..e * w]));
    let mut out: Vec<[f64; O]> = Vec::with_capacity(n);
    let slots = &mut out.spare_capacity_mut()[..n];
    // Each part (all rows on one thread, or CHUNK rows per task) runs the same loop, compiled
    // once per instruction set: AVX2 vectorises what the SSE2 baseline leaves scalar.
    let part = |start: usize, slots: &mut [MaybeUninit<[f64; O]>]| {
        crate::simd::dispatch(Rows { start, kernel: &kernel, inputs_bad: &inputs_bad, slots })
    };
    let bad = if threads_for(n) == 1 {
        part(0, slots)
    } else {
        pool().install(|| {
            slots
                .par_chunks_mut(CHUNK)
                .enumerate()
                .map(|(c, s)| part(c * CHUNK, s))
                .reduce(|| false, |a, b| a | b)
        })
    };
    // SAFETY: the parts cover the first `n` slots, and each wrote every one of its slots
    // ([`Rows`]); the capacity is `n`.
    #[allow(unsafe_code)]
    unsafe {
        out.set_len(n)
    };
    if bad || single_bad {
        settle_bad_rows(inputs, &mut out, invalid)?;
    }
    Ok(out)
}

/// `row(i)` for every `i` in `0..n`, written straight into a new `Vec` (no zero fill first, which
/// on memory the heap reuses is a memset as long as the loop itself), with the OR of the flags
/// each row returns. One plain loop per part, run by [`crate::simd::dispatch`] (so it is
/// vectorised across rows on the AVX2 path when `row` has no branch); on the shared pool in
/// parts of [`CHUNK`] rows of the same output when the batch is large and threads are allowed.
/// The block kernels' driver: they flag the rare rows and redo them afterwards.
pub fn fill_rows<T, F, K>(n: usize, row: K) -> (Vec<T>, F)
where
    T: Send,
    F: Flags,
    K: RowFn<T, F> + Sync,
{
    let mut out: Vec<T> = Vec::with_capacity(n);
    let slots = &mut out.spare_capacity_mut()[..n];
    let part = |start: usize, slots: &mut [MaybeUninit<T>]| {
        crate::simd::dispatch(Fill { start, slots, row, flags: PhantomData })
    };
    let flags = if threads_for(n) == 1 {
        part(0, slots)
    } else {
        pool().install(|| {
            slots.par_chunks_mut(CHUNK).enumerate().map(|(c, s)| part(c * CHUNK, s)).reduce(F::none, F::or)
        })
    };
    // SAFETY: the parts cover the first `n` slots and each wrote every one of its slots
    // ([`Fill`]; a panic in `row` never reaches this line); the capacity is `n`.
    #[allow(unsafe_code)]
    unsafe {
        out.set_len(n)
    };
    (out, flags)
}

/// What a row of [`fill_rows`] flags, OR-ed over the rows: one word, or one per output
/// component (which stays a vertical OR when the loop is vectorised across rows).
pub trait Flags: Copy + Send {
    /// No flag set.
    fn none() -> Self;
    /// Both flags.
    fn or(self, b: Self) -> Self;
}

impl Flags for u64 {
    #[inline(always)]
    fn none() -> u64 {
        0
    }
    #[inline(always)]
    fn or(self, b: u64) -> u64 {
        self | b
    }
}

impl<const N: usize> Flags for [u64; N] {
    #[inline(always)]
    fn none() -> Self {
        [0; N]
    }
    #[inline(always)]
    fn or(self, b: Self) -> Self {
        std::array::from_fn(|k| self[k] | b[k])
    }
}

/// What [`fill_rows`] computes per row: a closure `Fn(usize) -> (T, F)`, or a block kernel that
/// uses fused multiply-adds where the path has them.
pub trait RowFn<T, F>: Copy {
    /// Row `i`; `FMA` as in [`crate::simd::Kernel::run`].
    fn row<const FMA: bool>(self, i: usize) -> (T, F);
}

impl<T, F, K: Fn(usize) -> (T, F) + Copy> RowFn<T, F> for K {
    #[inline(always)]
    fn row<const FMA: bool>(self, i: usize) -> (T, F) {
        self(i)
    }
}

/// [`fill_rows`]' loop over rows `start..start + slots.len()`; writes every slot.
struct Fill<'a, T, K, F> {
    start: usize,
    slots: &'a mut [MaybeUninit<T>],
    row: K,
    flags: PhantomData<F>,
}

impl<T, F: Flags, K: RowFn<T, F>> crate::simd::Kernel for Fill<'_, T, K, F> {
    type Output = F;

    #[inline(always)]
    fn run<const FMA: bool>(self) -> F {
        let row = self.row;
        let mut flags = F::none();
        for (k, slot) in self.slots.iter_mut().enumerate() {
            let (v, f) = row.row::<FMA>(self.start + k);
            flags = flags.or(f);
            slot.write(v);
        }
        flags
    }
}

/// `f(i)` for every `i` in `0..n`, written straight into a new `Vec` in one plain loop (which
/// the compiler can vectorise across rows): no zero fill first, which on memory the heap reuses
/// is a memset as long as the loop itself (`vec![0.0; n]` is one).
#[inline(always)]
fn collect_rows<T>(n: usize, mut f: impl FnMut(usize) -> T) -> Vec<T> {
    let mut out: Vec<T> = Vec::with_capacity(n);
    for (i, slot) in out.spare_capacity_mut()[..n].iter_mut().enumerate() {
        slot.write(f(i));
    }
    // SAFETY: the loop wrote each of the first `n` slots (a panic in `f` leaves the length 0);
    // the capacity is `n`.
    #[allow(unsafe_code)]
    unsafe {
        out.set_len(n)
    };
    out
}

/// `kernel(i)` for every `i` in `0..n` in one dispatched loop on the calling thread, testing only
/// the outputs: `None` if any is not finite, or if the batch is large enough for threads (then
/// [`map_rows`], whose parallel path writes in place). Only for kernels whose output is never
/// finite when an input is not (a product in which every input value meets a non-zero
/// factor, e.g. the Hamilton product): the caller then skips the input test and, on `None`,
/// runs [`map_rows`], which sorts the rows out.
pub fn map_rows_finite<const O: usize, K>(n: usize, kernel: K) -> Option<Vec<[f64; O]>>
where
    K: Fn(usize) -> [f64; O] + Copy,
{
    if threads_for(n) > 1 {
        return None;
    }
    crate::simd::dispatch(FiniteRows { n, kernel })
}

/// [`map_rows_finite`]' loop, for [`crate::simd::dispatch`].
struct FiniteRows<K> {
    n: usize,
    kernel: K,
}

impl<const O: usize, K: Fn(usize) -> [f64; O] + Copy> crate::simd::Kernel for FiniteRows<K> {
    type Output = Option<Vec<[f64; O]>>;

    #[inline(always)]
    fn run<const FMA: bool>(self) -> Self::Output {
        let kernel = self.kernel;
        // Per-component accumulators, as in [`Rows`].
        let mut bits = [0u64; O];
        let out = collect_rows(self.n, |i| {
            let row = kernel(i);
            for (b, x) in bits.iter_mut().zip(&row) {
                *b = non_finite_bits(*b, std::slice::from_ref(x));
            }
            row
        });
        (bits.iter().fold(0, |a, b| a | b) >> 63 == 0).then_some(out)
    }
}

/// [`map_rows`]' loop over rows `start..start + slots.len()`, for [`crate::simd::dispatch`]:
/// each row written straight into its slot, each block's inputs checked right after the kernel
/// read them (still in cache) and each output row tested in registers; whether any was bad.
/// It writes every slot.
struct Rows<'a, const O: usize, K, B> {
    start: usize,
    kernel: &'a K,
    inputs_bad: &'a B,
    slots: &'a mut [MaybeUninit<[f64; O]>],
}

impl<const O: usize, K, B> crate::simd::Kernel for Rows<'_, O, K, B>
where
    K: Fn(usize) -> [f64; O] + Copy,
    B: Fn(usize, usize) -> bool,
{
    type Output = bool;

    #[inline(always)]
    fn run<const FMA: bool>(self) -> bool {
        // The kernel by value: its captures then live in registers instead of being reloaded
        // after every store to a slot (which the compiler cannot prove they do not alias).
        // Writing in place: a buffer per block appended with `extend_from_slice` cost a memcpy
        // per block (a quarter of `multiply`'s time), a `push` per row a capacity check, and
        // `extend` over a mapped range a fold compiled without the target features.
        let kernel = *self.kernel;
        let mut bad = false;
        for (b, block) in self.slots.chunks_mut(BLOCK).enumerate() {
            let s = self.start + b * BLOCK;
            // Per-component accumulators: one vector test per row, reduced once per block.
            let mut bits = [0u64; O];
            for (k, slot) in block.iter_mut().enumerate() {
                let row = kernel(s + k);
                for (b, x) in bits.iter_mut().zip(&row) {
                    *b = non_finite_bits(*b, std::slice::from_ref(x));
                }
                slot.write(row);
            }
            bad |= bits.iter().fold(0, |a, b| a | b) >> 63 != 0 || (self.inputs_bad)(s, s + block.len());
        }
        bad
    }
}

/// Whether any value is NaN or infinite (exponent bits all set), without branches: the exponent
/// bits plus one unit carry into the sign bit only when they are all set. Only an integer and, add
/// and or per value, which vectorise on every level (a 64-bit compare needs SSE4.1: on the SSE2
/// baseline the test `bits & EXP == EXP` stayed scalar, ~4 instructions per value).
#[inline]
fn any_non_finite(xs: &[f64]) -> bool {
    non_finite_bits(0, xs) >> 63 != 0
}

/// `acc` with the sign bit set if any of `xs` is NaN or infinite (see [`any_non_finite`]).
#[inline(always)]
pub(crate) fn non_finite_bits(acc: u64, xs: &[f64]) -> u64 {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    const ONE: u64 = 1 << 52;
    xs.iter().fold(acc, |acc, x| acc | (x.to_bits() & EXP).wrapping_add(ONE))
}

/// Rows per block of the finiteness check (fits L1 together with its inputs).
const BLOCK: usize = 256;

/// The `invalid` of kernels that cannot fail on finite input (reported, never panicking,
/// should that ever be wrong).
pub fn never_invalid(row: usize) -> Error {
    Error::Value { arg: "input", msg: format!("internal error: finite row {row} gave a non-finite result.") }
}

/// The `invalid` of kernels whose only failure on finite input is an overflow of the result
/// (a product of components near the largest float): names `arg` and says so.
pub fn overflow(arg: &'static str, what: &'static str) -> impl Fn(usize) -> Error {
    move |row| Error::Value {
        arg,
        msg: format!("{what} in row {row} overflows (values too large to represent)."),
    }
}

/// The slow path: first infinite input is an error, NaN input rows give NaN output rows, any
/// other non-finite output is the caller's `invalid` error.
fn settle_bad_rows<const O: usize>(
    inputs: &[Input<'_>],
    out: &mut [[f64; O]],
    invalid: impl Fn(usize) -> Error,
) -> Result<()> {
    for (i, slot) in out.iter_mut().enumerate() {
        let mut missing = false;
        for inp in inputs {
            let row = inp.row(i);
            if row.iter().any(|x| x.is_infinite()) {
                return Err(Error::NonFinite { arg: inp.name, row: if inp.rows() == 1 { 0 } else { i } });
            }
            missing |= row.iter().any(|x| x.is_nan());
        }
        if missing {
            *slot = [f64::NAN; O];
        } else if !slot.iter().all(|x| x.is_finite()) {
            return Err(invalid(i));
        }
    }
    Ok(())
}

/// Rows per parallel task: large enough to amortise scheduling, small enough to balance.
const CHUNK: usize = 1 << 14;

/// The thread setting; 0 until set, which means one per available core.
static THREADS: AtomicUsize = AtomicUsize::new(0);
static POOL: Mutex<Option<(usize, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

/// The most threads [`set_num_threads`] accepts: more would only exhaust the system (each
/// thread is spawned when the pool is next used).
pub const MAX_THREADS: usize = 1024;

/// Sets how many threads batch functions and `run_many` may use: 0 (and the default) means one
/// per available core, 1 single-threaded (as in the worker processes of a pool of one's own);
/// at most [`MAX_THREADS`]. Batches below a few tens of thousands of rows always run on the
/// calling thread, where threading would cost more than it saves.
pub fn set_num_threads(n: usize) -> Result<()> {
    if n > MAX_THREADS {
        return Err(Error::Value {
            arg: "n",
            msg: format!("expected at most {MAX_THREADS} threads (0: one per core), got {n}."),
        });
    }
    THREADS.store(n, Ordering::Relaxed);
    Ok(())
}

/// The number of threads batch functions and `run_many` may use.
pub fn num_threads() -> usize {
    match THREADS.load(Ordering::Relaxed) {
        0 => std::thread::available_parallelism().map_or(1, |p| p.get()),
        n => n,
    }
}

fn threads_for(n: usize) -> usize {
    if n < 2 * CHUNK { 1 } else { num_threads() }
}

/// The shared pool for the current thread setting (rebuilt when the setting changes).
pub fn pool() -> Arc<rayon::ThreadPool> {
    let n = num_threads();
    let mut guard = POOL.lock().unwrap_or_else(|e| e.into_inner());
    match &*guard {
        Some((m, p)) if *m == n => p.clone(),
        _ => {
            let p = Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .expect("building a thread pool only fails when threads cannot be spawned"),
            );
            *guard = Some((n, p.clone()));
            p
        }
    }
}

/// `f` over consecutive chunks of `rows` (a block kernel's driver): on the shared pool in parts of
/// [`CHUNK`] rows when the batch is large and threads are allowed, else in one call; the parts'
/// outputs concatenated in order, `None` if any part gave up.
pub fn in_parts<T: Sync, R: Send + Clone>(
    rows: &[T],
    f: impl Fn(&[T]) -> Option<Vec<R>> + Sync + Send,
) -> Option<Vec<R>> {
    if threads_for(rows.len()) == 1 {
        return f(rows);
    }
    let parts: Vec<Option<Vec<R>>> = pool().install(|| rows.par_chunks(CHUNK).map(&f).collect());
    let mut out = Vec::with_capacity(rows.len());
    for part in parts {
        out.extend_from_slice(&part?);
    }
    Some(out)
}

/// `f` of each item, in order: on the shared pool when there are several items and threads,
/// else on the calling thread (many recordings, one task each).
pub fn each<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync + Send) -> Vec<R> {
    use rayon::prelude::*;
    if num_threads() <= 1 || items.len() <= 1 {
        return items.iter().map(f).collect();
    }
    pool().install(|| items.par_iter().map(f).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_values_are_found_and_only_they() {
        let finite = [0.0, -0.0, 1.0, -1.0, f64::MAX, f64::MIN, f64::MIN_POSITIVE, 5e-324, -5e-324, 1e308];
        assert!(!any_non_finite(&finite));
        for bad in [f64::NAN, -f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            for at in 0..finite.len() {
                let mut xs = finite;
                xs[at] = bad;
                assert!(any_non_finite(&xs), "{bad} at {at}");
            }
        }
        assert!(!any_non_finite(&[]));
    }

    #[test]
    fn nan_rows_stay_in_their_rows_and_inf_is_an_error() {
        let a = [[1.0, 2.0], [f64::NAN, 0.0], [3.0, 4.0]];
        let inp = [Input::new("a", &a)];
        let out = map_rows(&inp, |i| [a[i][0] + a[i][1]], |_| unreachable!()).unwrap();
        assert_eq!(out[0], [3.0]);
        assert!(out[1][0].is_nan());
        assert_eq!(out[2], [7.0]);
        let b = [[1.0, f64::INFINITY]];
        let inp = [Input::new("b", &b)];
        let err = map_rows(&inp, |i| [b[i][0]], |_| unreachable!()).unwrap_err();
        assert_eq!(err, Error::NonFinite { arg: "b", row: 0 });
    }

    #[test]
    fn invalid_finite_rows_report_the_callers_error() {
        let a = [[1.0], [0.0]];
        let inp = [Input::new("a", &a)];
        let err =
            map_rows(&inp, |i| [1.0 / a[i][0] * 0.0 / a[i][0]], |row| Error::ZeroNorm { arg: "a", row })
                .unwrap_err();
        assert_eq!(err, Error::ZeroNorm { arg: "a", row: 1 });
    }

    #[test]
    fn a_bad_row_is_found_in_any_block_and_component() {
        // The serial loop tests outputs per component in registers and inputs per block: a
        // bad value must be found wherever it falls, across block edges and the short last block.
        let n = 3 * BLOCK + 7;
        let a: Vec<[f64; 4]> = (0..n).map(|i| [i as f64, 1.0, 2.0, 3.0]).collect();
        for row in [0, BLOCK - 1, BLOCK, 2 * BLOCK + 3, n - 1] {
            for comp in 0..4 {
                let kernel = |i: usize| {
                    let mut r = a[i];
                    if i == row {
                        r[comp] = f64::INFINITY;
                    }
                    r
                };
                let err = map_rows(&[Input::new("a", &a)], kernel, |row| Error::ZeroNorm { arg: "a", row });
                assert_eq!(
                    err.unwrap_err(),
                    Error::ZeroNorm { arg: "a", row },
                    "row {row}, component {comp}"
                );
                let mut b = a.clone();
                b[row][comp] = f64::NAN;
                let out = map_rows(&[Input::new("b", &b)], |i| [b[i][0] + 1.0], |_| unreachable!()).unwrap();
                assert!(out[row][0].is_nan() && out.iter().filter(|r| r[0].is_nan()).count() == 1);
            }
        }
    }

    #[test]
    fn fill_rows_writes_every_row_in_order_on_one_thread_or_more() {
        for threads in [1, 2] {
            set_num_threads(threads).unwrap();
            for n in [0, 1, 7, 1000, 3 * CHUNK + 5] {
                for flagged in [None, Some(0), Some(n / 2), Some(n.saturating_sub(1))] {
                    let flagged = flagged.filter(|&f| f < n);
                    let (out, flags) =
                        fill_rows(n, |i| ([i as f64, -(i as f64)], u64::from(Some(i) == flagged)));
                    assert_eq!(flags, u64::from(flagged.is_some()), "n {n}, {flagged:?}");
                    assert!(out.iter().enumerate().all(|(i, r)| *r == [i as f64, -(i as f64)]), "n {n}");
                }
            }
        }
        set_num_threads(1).unwrap();
    }

    #[test]
    fn broadcasting_and_length_mismatch() {
        let one = [[2.0]];
        let many = [[1.0], [2.0], [3.0]];
        let inp = [Input::new("p", &one), Input::new("q", &many)];
        assert_eq!(common_len(&inp).unwrap(), 3);
        let two = [[1.0], [2.0]];
        let inp = [Input::new("p", &two), Input::new("q", &many)];
        assert!(matches!(common_len(&inp), Err(Error::Length { got: (2, 3), .. })));
        let none: [[f64; 1]; 0] = [];
        let inp = [Input::new("p", &one), Input::new("q", &none)];
        assert_eq!(common_len(&inp).unwrap(), 0);
    }

    #[test]
    fn parallel_path_matches_serial() {
        let a: Vec<[f64; 1]> = (0..100_000).map(|i| [i as f64]).collect();
        let inp = [Input::new("a", &a)];
        let serial = map_rows(&inp, |i| [a[i][0] * 2.0], |_| unreachable!()).unwrap();
        set_num_threads(2).unwrap();
        let par = map_rows(&inp, |i| [a[i][0] * 2.0], |_| unreachable!()).unwrap();
        assert_eq!(serial, par);
        // Bad rows at the parts' edges: a NaN input row, then an invalid output row.
        for row in [CHUNK - 1, CHUNK, 2 * CHUNK, a.len() - 1] {
            let mut b = a.clone();
            b[row][0] = f64::NAN;
            let out = map_rows(&[Input::new("b", &b)], |i| [b[i][0] * 2.0], |_| unreachable!()).unwrap();
            assert!(out[row][0].is_nan() && out.iter().filter(|r| r[0].is_nan()).count() == 1);
            let kernel = |i: usize| [if i == row { f64::INFINITY } else { a[i][0] }];
            let err = map_rows(&inp, kernel, |row| Error::ZeroNorm { arg: "a", row }).unwrap_err();
            assert_eq!(err, Error::ZeroNorm { arg: "a", row });
        }
        set_num_threads(1).unwrap();
        // Refused without touching the setting (spawning 2⁶³ threads would exhaust the system).
        assert!(set_num_threads(MAX_THREADS + 1).unwrap_err().to_string().contains("`n`"));
        assert!(set_num_threads(usize::MAX).is_err());
        assert_eq!(num_threads(), 1);
    }
}
