//! Thin single-threaded wrappers over faer's dense routines.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{LltError, cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::cholesky::llt::inverse::{inverse, inverse_scratch};
use faer::{Mat, MatMut, MatRef, Par};

/// Factors a symmetric positive-definite matrix in place (lower triangle; the strict upper
/// triangle is zeroed), single-threaded.
pub fn cholesky_lower(mut a: MatMut<'_, f64>) -> Result<(), LltError> {
    let n = a.nrows();
    let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
        n,
        Par::Seq,
        Default::default(),
    ));
    let stack = MemStack::new(&mut mem);
    cholesky_in_place(
        a.as_mut(),
        Default::default(),
        Par::Seq,
        stack,
        Default::default(),
    )?;
    for j in 0..n {
        for i in 0..j {
            a[(i, j)] = 0.0;
        }
    }
    Ok(())
}

/// `(L Lᵀ)⁻¹` from a lower Cholesky factor (only the lower triangle of the result is filled).
pub fn llt_inverse_lower(l: MatRef<'_, f64>) -> Mat<f64> {
    let n = l.nrows();
    let mut out = Mat::<f64>::zeros(n, n);
    let mut mem = MemBuffer::new(inverse_scratch::<f64>(n, Par::Seq));
    let stack = MemStack::new(&mut mem);
    inverse(out.as_mut(), l, Par::Seq, stack);
    out
}
