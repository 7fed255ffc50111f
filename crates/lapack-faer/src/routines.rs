//! The exported routines. Each `extern "C"` function validates its arguments in the order the
//! reference implementation does, then runs a safe body under `catch_unwind`.

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::prelude::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, MatMut, MatRef, Par, Side};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// The reference `xerbla`: BLAS routines have no `info`, so a bad argument is reported here.
fn xerbla(name: &str, position: i32) {
    eprintln!(" ** On entry to {name} parameter number {position} had an illegal value");
}

/// Runs a BLAS body; a panic is reported instead of unwinding across the FFI boundary.
fn guard_blas(name: &str, body: impl FnOnce()) {
    if catch_unwind(AssertUnwindSafe(body)).is_err() {
        eprintln!(" ** {name}: internal error in the faer shim; output left as it was");
    }
}

/// Runs a LAPACK body returning its `info`; a panic becomes a positive `info` past any valid one.
fn guard_lapack(info: *mut i32, body: impl FnOnce() -> i32) {
    let code = catch_unwind(AssertUnwindSafe(body)).unwrap_or(i32::MAX);
    // SAFETY: the caller passes a valid `info` pointer (Fortran ABI).
    unsafe { *info = code };
}

fn upper(c: *const u8) -> u8 {
    // SAFETY: a Fortran CHARACTER*1 argument is a pointer to one byte.
    unsafe { (*c).to_ascii_uppercase() }
}

fn is_trans(c: u8) -> Option<bool> {
    match c {
        b'N' => Some(false),
        b'T' | b'C' => Some(true),
        _ => None,
    }
}

fn side_of(c: u8) -> Option<Side> {
    match c {
        b'U' => Some(Side::Upper),
        b'L' => Some(Side::Lower),
        _ => None,
    }
}

/// A column-major view; `nrows`/`ncols` must be positive (the pointer may dangle otherwise).
unsafe fn view<'a>(ptr: *const f64, nrows: usize, ncols: usize, ld: usize) -> MatRef<'a, f64> {
    MatRef::from_raw_parts(ptr, nrows, ncols, 1, ld as isize)
}

unsafe fn view_mut<'a>(ptr: *mut f64, nrows: usize, ncols: usize, ld: usize) -> MatMut<'a, f64> {
    MatMut::from_raw_parts_mut(ptr, nrows, ncols, 1, ld as isize)
}

/// op(A) for a stored matrix of `stored_rows × stored_cols`.
unsafe fn op_view<'a>(
    ptr: *const f64,
    trans: bool,
    stored_rows: usize,
    stored_cols: usize,
    ld: usize,
) -> MatRef<'a, f64> {
    let a = view(ptr, stored_rows, stored_cols, ld);
    if trans {
        a.transpose()
    } else {
        a
    }
}

/// A full symmetric copy of the `side` triangle of an `n × n` stored matrix.
unsafe fn symmetric_from_triangle(ptr: *const f64, n: usize, ld: usize, side: Side) -> Mat<f64> {
    let a = view(ptr, n, n, ld);
    Mat::from_fn(n, n, |i, j| {
        let (r, c) = match side {
            Side::Upper => (i.min(j), i.max(j)),
            Side::Lower => (i.max(j), i.min(j)),
        };
        a[(r, c)]
    })
}

fn in_triangle(side: Side, i: usize, j: usize) -> bool {
    match side {
        Side::Upper => i <= j,
        Side::Lower => i >= j,
    }
}

/// Offset of element `i` of a strided BLAS vector of length `len` (negative `inc` runs backwards).
fn strided(i: usize, len: usize, inc: i32) -> usize {
    let step = inc.unsigned_abs() as usize;
    if inc > 0 {
        i * step
    } else {
        (len - 1 - i) * step
    }
}

unsafe fn gather(ptr: *const f64, len: usize, inc: i32) -> Mat<f64> {
    Mat::from_fn(len, 1, |i, _| *ptr.add(strided(i, len, inc)))
}

/// y := beta*y + alpha*t, never reading y when beta == 0.
unsafe fn scatter_axpby(ptr: *mut f64, len: usize, inc: i32, alpha: f64, t: &Mat<f64>, beta: f64) {
    for i in 0..len {
        let yi = ptr.add(strided(i, len, inc));
        let scaled = if beta == 0.0 { 0.0 } else { beta * *yi };
        *yi = scaled + alpha * t[(i, 0)];
    }
}

/// C := beta*C on the whole `m × n` block, never reading C when beta == 0.
fn scale_all(c: &mut MatMut<'_, f64>, beta: f64) {
    if beta == 1.0 {
        return;
    }
    for j in 0..c.ncols() {
        for i in 0..c.nrows() {
            c[(i, j)] = if beta == 0.0 { 0.0 } else { beta * c[(i, j)] };
        }
    }
}

/// Triangle update C := beta*C + alpha*T on the `side` triangle only.
fn update_triangle(c: &mut MatMut<'_, f64>, side: Side, alpha: f64, t: MatRef<'_, f64>, beta: f64) {
    let n = c.nrows();
    for j in 0..n {
        for i in 0..n {
            if in_triangle(side, i, j) {
                let scaled = if beta == 0.0 { 0.0 } else { beta * c[(i, j)] };
                c[(i, j)] = scaled + alpha * t[(i, j)];
            }
        }
    }
}

fn dim(v: i32) -> usize {
    v.max(0) as usize
}

// ---------------------------------------------------------------------------------------------
// BLAS level 2 and 3
// ---------------------------------------------------------------------------------------------

/// `C := alpha op(A) op(B) + beta C` (BLAS dgemm).
#[no_mangle]
pub unsafe extern "C" fn dgemm_(
    transa: *const u8,
    transb: *const u8,
    m: *const i32,
    n: *const i32,
    k: *const i32,
    alpha: *const f64,
    a: *const f64,
    lda: *const i32,
    b: *const f64,
    ldb: *const i32,
    beta: *const f64,
    c: *mut f64,
    ldc: *const i32,
) {
    let (ta, tb) = (is_trans(upper(transa)), is_trans(upper(transb)));
    let (m, n, k, lda, ldb, ldc) = (*m, *n, *k, *lda, *ldb, *ldc);
    let (alpha, beta) = (*alpha, *beta);
    let (Some(ta), Some(tb)) = (ta, tb) else {
        return xerbla("DGEMM ", if ta.is_none() { 1 } else { 2 });
    };
    let nrowa = if ta { k } else { m };
    let nrowb = if tb { n } else { k };
    let bad = [
        (m < 0, 3),
        (n < 0, 4),
        (k < 0, 5),
        (lda < nrowa.max(1), 8),
        (ldb < nrowb.max(1), 10),
        (ldc < m.max(1), 13),
    ];
    if let Some(&(_, pos)) = bad.iter().find(|(b, _)| *b) {
        return xerbla("DGEMM ", pos);
    }
    if m == 0 || n == 0 || ((alpha == 0.0 || k == 0) && beta == 1.0) {
        return;
    }
    guard_blas("DGEMM", || {
        let (m, n, k) = (dim(m), dim(n), dim(k));
        let mut cm = view_mut(c, m, n, dim(ldc));
        scale_all(&mut cm, beta);
        if alpha != 0.0 && k > 0 {
            let (ar, ac) = if ta { (k, m) } else { (m, k) };
            let (br, bc) = if tb { (n, k) } else { (k, n) };
            let opa = op_view(a, ta, ar, ac, dim(lda));
            let opb = op_view(b, tb, br, bc, dim(ldb));
            matmul(cm, Accum::Add, opa, opb, alpha, Par::Seq);
        }
    });
}

/// `y := alpha op(A) x + beta y` (BLAS dgemv).
#[no_mangle]
pub unsafe extern "C" fn dgemv_(
    trans: *const u8,
    m: *const i32,
    n: *const i32,
    alpha: *const f64,
    a: *const f64,
    lda: *const i32,
    x: *const f64,
    incx: *const i32,
    beta: *const f64,
    y: *mut f64,
    incy: *const i32,
) {
    let Some(t) = is_trans(upper(trans)) else {
        return xerbla("DGEMV ", 1);
    };
    let (m, n, lda, incx, incy) = (*m, *n, *lda, *incx, *incy);
    let (alpha, beta) = (*alpha, *beta);
    let bad = [
        (m < 0, 2),
        (n < 0, 3),
        (lda < m.max(1), 6),
        (incx == 0, 8),
        (incy == 0, 11),
    ];
    if let Some(&(_, pos)) = bad.iter().find(|(b, _)| *b) {
        return xerbla("DGEMV ", pos);
    }
    if m == 0 || n == 0 || (alpha == 0.0 && beta == 1.0) {
        return;
    }
    guard_blas("DGEMV", || {
        let (m, n) = (dim(m), dim(n));
        let (lenx, leny) = if t { (m, n) } else { (n, m) };
        let xv = gather(x, lenx, incx);
        let mut prod = Mat::<f64>::zeros(leny, 1);
        if alpha != 0.0 {
            let opa = op_view(a, t, m, n, dim(lda));
            matmul(
                prod.as_mut(),
                Accum::Replace,
                opa,
                xv.as_ref(),
                1.0,
                Par::Seq,
            );
        }
        scatter_axpby(y, leny, incy, alpha, &prod, beta);
    });
}

/// `y := alpha A x + beta y`, A symmetric stored in its `uplo` triangle (BLAS dsymv).
#[no_mangle]
pub unsafe extern "C" fn dsymv_(
    uplo: *const u8,
    n: *const i32,
    alpha: *const f64,
    a: *const f64,
    lda: *const i32,
    x: *const f64,
    incx: *const i32,
    beta: *const f64,
    y: *mut f64,
    incy: *const i32,
) {
    let Some(side) = side_of(upper(uplo)) else {
        return xerbla("DSYMV ", 1);
    };
    let (n, lda, incx, incy) = (*n, *lda, *incx, *incy);
    let (alpha, beta) = (*alpha, *beta);
    let bad = [
        (n < 0, 2),
        (lda < n.max(1), 5),
        (incx == 0, 7),
        (incy == 0, 10),
    ];
    if let Some(&(_, pos)) = bad.iter().find(|(b, _)| *b) {
        return xerbla("DSYMV ", pos);
    }
    if n == 0 || (alpha == 0.0 && beta == 1.0) {
        return;
    }
    guard_blas("DSYMV", || {
        let n = dim(n);
        let xv = gather(x, n, incx);
        let mut prod = Mat::<f64>::zeros(n, 1);
        if alpha != 0.0 {
            let full = symmetric_from_triangle(a, n, dim(lda), side);
            matmul(
                prod.as_mut(),
                Accum::Replace,
                full.as_ref(),
                xv.as_ref(),
                1.0,
                Par::Seq,
            );
        }
        scatter_axpby(y, n, incy, alpha, &prod, beta);
    });
}

/// `C := alpha A Aᵀ + beta C` (or `Aᵀ A`), only the `uplo` triangle of C (BLAS dsyrk).
#[no_mangle]
pub unsafe extern "C" fn dsyrk_(
    uplo: *const u8,
    trans: *const u8,
    n: *const i32,
    k: *const i32,
    alpha: *const f64,
    a: *const f64,
    lda: *const i32,
    beta: *const f64,
    c: *mut f64,
    ldc: *const i32,
) {
    let (side, t) = (side_of(upper(uplo)), is_trans(upper(trans)));
    let (Some(side), Some(t)) = (side, t) else {
        return xerbla("DSYRK ", if side.is_none() { 1 } else { 2 });
    };
    let (n, k, lda, ldc) = (*n, *k, *lda, *ldc);
    let (alpha, beta) = (*alpha, *beta);
    let nrowa = if t { k } else { n };
    let bad = [
        (n < 0, 3),
        (k < 0, 4),
        (lda < nrowa.max(1), 7),
        (ldc < n.max(1), 10),
    ];
    if let Some(&(_, pos)) = bad.iter().find(|(b, _)| *b) {
        return xerbla("DSYRK ", pos);
    }
    if n == 0 || ((alpha == 0.0 || k == 0) && beta == 1.0) {
        return;
    }
    guard_blas("DSYRK", || {
        let (n, k) = (dim(n), dim(k));
        let mut prod = Mat::<f64>::zeros(n, n);
        if alpha != 0.0 && k > 0 {
            let (ar, ac) = if t { (k, n) } else { (n, k) };
            let opa = op_view(a, t, ar, ac, dim(lda));
            matmul(
                prod.as_mut(),
                Accum::Replace,
                opa,
                opa.transpose(),
                1.0,
                Par::Seq,
            );
        }
        let mut cm = view_mut(c, n, n, dim(ldc));
        update_triangle(&mut cm, side, alpha, prod.as_ref(), beta);
    });
}

/// `C := alpha (A Bᵀ + B Aᵀ) + beta C` (or `Aᵀ B + Bᵀ A`), only the `uplo` triangle (BLAS dsyr2k).
#[no_mangle]
pub unsafe extern "C" fn dsyr2k_(
    uplo: *const u8,
    trans: *const u8,
    n: *const i32,
    k: *const i32,
    alpha: *const f64,
    a: *const f64,
    lda: *const i32,
    b: *const f64,
    ldb: *const i32,
    beta: *const f64,
    c: *mut f64,
    ldc: *const i32,
) {
    let (side, t) = (side_of(upper(uplo)), is_trans(upper(trans)));
    let (Some(side), Some(t)) = (side, t) else {
        return xerbla("DSYR2K", if side.is_none() { 1 } else { 2 });
    };
    let (n, k, lda, ldb, ldc) = (*n, *k, *lda, *ldb, *ldc);
    let (alpha, beta) = (*alpha, *beta);
    let nrow = if t { k } else { n };
    let bad = [
        (n < 0, 3),
        (k < 0, 4),
        (lda < nrow.max(1), 7),
        (ldb < nrow.max(1), 9),
        (ldc < n.max(1), 12),
    ];
    if let Some(&(_, pos)) = bad.iter().find(|(b, _)| *b) {
        return xerbla("DSYR2K", pos);
    }
    if n == 0 || ((alpha == 0.0 || k == 0) && beta == 1.0) {
        return;
    }
    guard_blas("DSYR2K", || {
        let (n, k) = (dim(n), dim(k));
        let mut prod = Mat::<f64>::zeros(n, n);
        if alpha != 0.0 && k > 0 {
            let (r, cc) = if t { (k, n) } else { (n, k) };
            let opa = op_view(a, t, r, cc, dim(lda));
            let opb = op_view(b, t, r, cc, dim(ldb));
            matmul(
                prod.as_mut(),
                Accum::Replace,
                opa,
                opb.transpose(),
                1.0,
                Par::Seq,
            );
            matmul(
                prod.as_mut(),
                Accum::Add,
                opb,
                opa.transpose(),
                1.0,
                Par::Seq,
            );
        }
        let mut cm = view_mut(c, n, n, dim(ldc));
        update_triangle(&mut cm, side, alpha, prod.as_ref(), beta);
    });
}

// ---------------------------------------------------------------------------------------------
// LAPACK: Cholesky, LU, eigen, SVD
// ---------------------------------------------------------------------------------------------

/// Cholesky factorisation `A = L Lᵀ` (uplo L) or `A = Uᵀ U` (uplo U) in place (LAPACK dpotrf).
/// `info = k > 0`: the leading minor of order k is not positive definite (A left unchanged).
#[no_mangle]
pub unsafe extern "C" fn dpotrf_(
    uplo: *const u8,
    n: *const i32,
    a: *mut f64,
    lda: *const i32,
    info: *mut i32,
) {
    let side = side_of(upper(uplo));
    let (n, lda) = (*n, *lda);
    guard_lapack(info, || {
        let Some(side) = side else { return -1 };
        if n < 0 {
            return -2;
        }
        if lda < n.max(1) {
            return -4;
        }
        if n == 0 {
            return 0;
        }
        let n = dim(n);
        let full = symmetric_from_triangle(a, n, dim(lda), side);
        let l = match full.llt(Side::Lower) {
            Ok(llt) => llt.L().to_owned(),
            Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) => {
                return index as i32 + 1
            }
        };
        if let Some(bad) = (0..n).find(|&i| l[(i, i)].is_nan() || l[(i, i)] <= 0.0) {
            return bad as i32 + 1;
        }
        let mut am = view_mut(a, n, n, dim(lda));
        for j in 0..n {
            for i in j..n {
                match side {
                    Side::Lower => am[(i, j)] = l[(i, j)],
                    Side::Upper => am[(j, i)] = l[(i, j)],
                }
            }
        }
        0
    });
}

/// Solves `A X = B` with the factor from [`dpotrf_`] (LAPACK dpotrs).
#[no_mangle]
pub unsafe extern "C" fn dpotrs_(
    uplo: *const u8,
    n: *const i32,
    nrhs: *const i32,
    a: *const f64,
    lda: *const i32,
    b: *mut f64,
    ldb: *const i32,
    info: *mut i32,
) {
    let side = side_of(upper(uplo));
    let (n, nrhs, lda, ldb) = (*n, *nrhs, *lda, *ldb);
    guard_lapack(info, || {
        let Some(side) = side else { return -1 };
        let bad = [
            (n < 0, -2),
            (nrhs < 0, -3),
            (lda < n.max(1), -5),
            (ldb < n.max(1), -7),
        ];
        if let Some(&(_, code)) = bad.iter().find(|(b, _)| *b) {
            return code;
        }
        if n == 0 || nrhs == 0 {
            return 0;
        }
        let (n, nrhs) = (dim(n), dim(nrhs));
        let av = view(a, n, n, dim(lda));
        // The lower factor L with A = L Lᵀ, whichever triangle holds it.
        let l = Mat::from_fn(n, n, |i, j| match (i >= j, side) {
            (false, _) => 0.0,
            (true, Side::Lower) => av[(i, j)],
            (true, Side::Upper) => av[(j, i)],
        });
        let mut bm = view_mut(b, n, nrhs, dim(ldb));
        solve_lower_triangular_in_place(l.as_ref(), bm.rb_mut(), Par::Seq);
        solve_upper_triangular_in_place(l.as_ref().transpose(), bm.rb_mut(), Par::Seq);
        0
    });
}

/// Solves `A X = B` by LU with partial pivoting; A is overwritten by L (unit) and U, `ipiv`
/// holds the 1-based row interchanges (LAPACK dgesv). `info = i > 0`: U(i,i) is exactly zero.
#[no_mangle]
pub unsafe extern "C" fn dgesv_(
    n: *const i32,
    nrhs: *const i32,
    a: *mut f64,
    lda: *const i32,
    ipiv: *mut i32,
    b: *mut f64,
    ldb: *const i32,
    info: *mut i32,
) {
    let (n, nrhs, lda, ldb) = (*n, *nrhs, *lda, *ldb);
    guard_lapack(info, || {
        let bad = [
            (n < 0, -1),
            (nrhs < 0, -2),
            (lda < n.max(1), -4),
            (ldb < n.max(1), -7),
        ];
        if let Some(&(_, code)) = bad.iter().find(|(b, _)| *b) {
            return code;
        }
        if n == 0 {
            return 0;
        }
        let n = dim(n);
        let mut am = view_mut(a, n, n, dim(lda));
        let lu = am.rb().partial_piv_lu();
        let (l, u) = (lu.L(), lu.U());
        // faer: P A = L U with (P A) row i = A row forward[i]. LAPACK wants the same P as a
        // sequence of interchanges: at step i swap rows i and ipiv[i].
        let (forward, _) = lu.P().arrays();
        let mut position_of: Vec<usize> = (0..n).collect(); // original row -> current row
        let mut row_at: Vec<usize> = (0..n).collect(); // current row -> original row
        for (i, &orig) in forward.iter().enumerate() {
            let j = position_of[orig];
            *ipiv.add(i) = j as i32 + 1;
            let displaced = row_at[i];
            row_at.swap(i, j);
            position_of[orig] = i;
            position_of[displaced] = j;
        }
        for j in 0..n {
            for i in 0..n {
                am[(i, j)] = if i > j { l[(i, j)] } else { u[(i, j)] };
            }
        }
        if let Some(zero) = (0..n).find(|&i| u[(i, i)] == 0.0) {
            return zero as i32 + 1;
        }
        if nrhs == 0 {
            return 0;
        }
        let mut bm = view_mut(b, n, dim(nrhs), dim(ldb));
        let permuted = Mat::from_fn(n, dim(nrhs), |i, j| bm[(forward[i], j)]);
        bm.copy_from(&permuted);
        solve_lower_triangular_in_place(l, bm.rb_mut(), Par::Seq);
        solve_upper_triangular_in_place(u, bm.rb_mut(), Par::Seq);
        0
    });
}

/// Symmetric eigen-decomposition, eigenvalues ascending (LAPACK dsyevr). All three ranges
/// (`A` all, `V` in (vl, vu], `I` indices il..iu) are supported; `abstol` is ignored
/// (faer's own tolerance is used).
#[no_mangle]
pub unsafe extern "C" fn dsyevr_(
    jobz: *const u8,
    range: *const u8,
    uplo: *const u8,
    n: *const i32,
    a: *mut f64,
    lda: *const i32,
    vl: *const f64,
    vu: *const f64,
    il: *const i32,
    iu: *const i32,
    _abstol: *const f64,
    m: *mut i32,
    w: *mut f64,
    z: *mut f64,
    ldz: *const i32,
    isuppz: *mut i32,
    work: *mut f64,
    lwork: *const i32,
    iwork: *mut i32,
    liwork: *const i32,
    info: *mut i32,
) {
    let (jobz, range, uplo) = (upper(jobz), upper(range), upper(uplo));
    let (n, lda, ldz, lwork, liwork) = (*n, *lda, *ldz, *lwork, *liwork);
    let (vl, vu, il, iu) = (*vl, *vu, *il, *iu);
    guard_lapack(info, || {
        let want_vectors = match jobz {
            b'V' => true,
            b'N' => false,
            _ => return -1,
        };
        if !matches!(range, b'A' | b'V' | b'I') {
            return -2;
        }
        let Some(side) = side_of(uplo) else { return -3 };
        let lwork_min = (26 * n).max(1);
        let liwork_min = (10 * n).max(1);
        let query = lwork == -1 || liwork == -1;
        let bad = [
            (n < 0, -4),
            (lda < n.max(1), -6),
            (range == b'V' && n > 0 && vu <= vl, -8),
            (range == b'I' && (il < 1 || il > n.max(1)), -9),
            (range == b'I' && (iu < n.min(il) || iu > n), -10),
            (ldz < 1 || (want_vectors && ldz < n), -15),
            (lwork < lwork_min && !query, -18),
            (liwork < liwork_min && !query, -20),
        ];
        if let Some(&(_, code)) = bad.iter().find(|(b, _)| *b) {
            return code;
        }
        if query {
            *work = lwork_min as f64;
            *iwork = liwork_min;
            return 0;
        }
        *m = 0;
        if n == 0 {
            return 0;
        }
        let n = dim(n);
        let full = symmetric_from_triangle(a, n, dim(lda), side);
        let (values, vectors) = if want_vectors {
            match full.self_adjoint_eigen(Side::Lower) {
                Ok(evd) => {
                    let s = evd.S().column_vector().iter().copied().collect::<Vec<_>>();
                    (s, Some(evd.U().to_owned()))
                }
                Err(_) => return 1,
            }
        } else {
            match full.self_adjoint_eigenvalues(Side::Lower) {
                Ok(s) => (s, None),
                Err(_) => return 1,
            }
        };
        if values.iter().any(|v| !v.is_finite()) {
            return 1;
        }
        let selected: Vec<usize> = match range {
            b'A' => (0..n).collect(),
            b'I' => (dim(il) - 1..dim(iu)).collect(),
            _ => (0..n)
                .filter(|&i| values[i] > vl && values[i] <= vu)
                .collect(),
        };
        for (out, &i) in selected.iter().enumerate() {
            *w.add(out) = values[i];
            if let Some(u) = &vectors {
                let mut zm = view_mut(z, n, selected.len(), dim(ldz));
                let nonzero: Vec<usize> = (0..n).filter(|&r| u[(r, i)] != 0.0).collect();
                for r in 0..n {
                    zm[(r, out)] = u[(r, i)];
                }
                *isuppz.add(2 * out) = nonzero.first().map_or(1, |&r| r as i32 + 1);
                *isuppz.add(2 * out + 1) = nonzero.last().map_or(1, |&r| r as i32 + 1);
            }
        }
        *m = selected.len() as i32;
        0
    });
}

/// Which singular vectors to produce and where (the JOB arguments of dgesdd/dgesvd).
#[derive(Clone, Copy, PartialEq, Eq)]
enum VectorJob {
    All,
    Thin,
    Overwrite,
    None,
}

fn vector_job(c: u8) -> Option<VectorJob> {
    match c {
        b'A' => Some(VectorJob::All),
        b'S' => Some(VectorJob::Thin),
        b'O' => Some(VectorJob::Overwrite),
        b'N' => Some(VectorJob::None),
        _ => None,
    }
}

/// Shared SVD body: computes `A = U Σ Vᵀ` and writes σ (descending), U and Vᵀ as the jobs ask.
/// `Overwrite` for U puts its first min(m,n) columns into A; for Vᵀ its first min(m,n) rows.
unsafe fn svd_into(
    m: usize,
    n: usize,
    a: *mut f64,
    lda: usize,
    s: *mut f64,
    (u, ldu, job_u): (*mut f64, usize, VectorJob),
    (vt, ldvt, job_vt): (*mut f64, usize, VectorJob),
) -> i32 {
    let mn = m.min(n);
    let am = view(a, m, n, lda).to_owned();
    let need_vectors = job_u != VectorJob::None || job_vt != VectorJob::None;
    if !need_vectors {
        return match am.singular_values() {
            Ok(values) if values.iter().all(|v| v.is_finite()) => {
                for (i, v) in values.iter().enumerate() {
                    *s.add(i) = *v;
                }
                0
            }
            _ => 1,
        };
    }
    let full = job_u == VectorJob::All || job_vt == VectorJob::All;
    let svd = match if full { am.svd() } else { am.thin_svd() } {
        Ok(svd) => svd,
        Err(_) => return 1,
    };
    let (uf, vf) = (svd.U(), svd.V());
    let sigma = svd.S().column_vector();
    if sigma.iter().any(|v| !v.is_finite()) {
        return 1;
    }
    for i in 0..mn {
        *s.add(i) = sigma[i];
    }
    let ucols = if job_u == VectorJob::All { m } else { mn };
    match job_u {
        VectorJob::All | VectorJob::Thin => {
            view_mut(u, m, ucols, ldu).copy_from(uf.subcols(0, ucols))
        }
        VectorJob::Overwrite => view_mut(a, m, mn, lda).copy_from(uf.subcols(0, mn)),
        VectorJob::None => {}
    }
    let vrows = if job_vt == VectorJob::All { n } else { mn };
    match job_vt {
        VectorJob::All | VectorJob::Thin => {
            view_mut(vt, vrows, n, ldvt).copy_from(vf.subcols(0, vrows).transpose())
        }
        VectorJob::Overwrite => view_mut(a, mn, n, lda).copy_from(vf.subcols(0, mn).transpose()),
        VectorJob::None => {}
    }
    0
}

/// Singular value decomposition, divide-and-conquer interface (LAPACK dgesdd); singular values
/// descending. `jobz = O` overwrites A with U (m ≥ n) or with Vᵀ (m < n), as LAPACK does.
#[no_mangle]
pub unsafe extern "C" fn dgesdd_(
    jobz: *const u8,
    m: *const i32,
    n: *const i32,
    a: *mut f64,
    lda: *const i32,
    s: *mut f64,
    u: *mut f64,
    ldu: *const i32,
    vt: *mut f64,
    ldvt: *const i32,
    work: *mut f64,
    lwork: *const i32,
    _iwork: *mut i32,
    info: *mut i32,
) {
    let job = vector_job(upper(jobz));
    let (m, n, lda, ldu, ldvt, lwork) = (*m, *n, *lda, *ldu, *ldvt, *lwork);
    guard_lapack(info, || {
        let Some(job) = job else { return -1 };
        let (mn, mx) = (m.min(n).max(0), m.max(n).max(0));
        let overwrite_u = job == VectorJob::Overwrite && m >= n;
        let u_needed = matches!(job, VectorJob::All | VectorJob::Thin)
            || (job == VectorJob::Overwrite && m < n);
        let ldvt_min = match job {
            VectorJob::All => n,
            VectorJob::Thin => mn,
            VectorJob::Overwrite if overwrite_u => n,
            _ => 1,
        };
        let lwork_min = match job {
            VectorJob::None => 3 * mn + mx.max(7 * mn),
            _ => 3 * mn + mx.max(5 * mn * mn + 4 * mn),
        }
        .max(1);
        let bad = [
            (m < 0, -2),
            (n < 0, -3),
            (lda < m.max(1), -5),
            (ldu < 1 || (u_needed && ldu < m), -8),
            (ldvt < ldvt_min.max(1), -10),
            (lwork < lwork_min && lwork != -1, -12),
        ];
        if let Some(&(_, code)) = bad.iter().find(|(b, _)| *b) {
            return code;
        }
        if lwork == -1 {
            *work = lwork_min as f64;
            return 0;
        }
        if m == 0 || n == 0 {
            return 0;
        }
        let (job_u, job_vt) = match job {
            VectorJob::Overwrite if overwrite_u => (VectorJob::Overwrite, VectorJob::Thin),
            VectorJob::Overwrite => (VectorJob::Thin, VectorJob::Overwrite),
            other => (other, other),
        };
        svd_into(
            dim(m),
            dim(n),
            a,
            dim(lda),
            s,
            (u, dim(ldu), job_u),
            (vt, dim(ldvt), job_vt),
        )
    });
}

/// Singular value decomposition, QR interface (LAPACK dgesvd); singular values descending.
#[no_mangle]
pub unsafe extern "C" fn dgesvd_(
    jobu: *const u8,
    jobvt: *const u8,
    m: *const i32,
    n: *const i32,
    a: *mut f64,
    lda: *const i32,
    s: *mut f64,
    u: *mut f64,
    ldu: *const i32,
    vt: *mut f64,
    ldvt: *const i32,
    work: *mut f64,
    lwork: *const i32,
    info: *mut i32,
) {
    let (job_u, job_vt) = (vector_job(upper(jobu)), vector_job(upper(jobvt)));
    let (m, n, lda, ldu, ldvt, lwork) = (*m, *n, *lda, *ldu, *ldvt, *lwork);
    guard_lapack(info, || {
        let Some(job_u) = job_u else { return -1 };
        let Some(job_vt) = job_vt else { return -2 };
        if job_u == VectorJob::Overwrite && job_vt == VectorJob::Overwrite {
            return -2;
        }
        let (mn, mx) = (m.min(n).max(0), m.max(n).max(0));
        let ldu_min = if matches!(job_u, VectorJob::All | VectorJob::Thin) {
            m
        } else {
            1
        };
        let ldvt_min = match job_vt {
            VectorJob::All => n,
            VectorJob::Thin => mn,
            _ => 1,
        };
        let lwork_min = (3 * mn + mx).max(5 * mn).max(1);
        let bad = [
            (m < 0, -3),
            (n < 0, -4),
            (lda < m.max(1), -6),
            (ldu < ldu_min.max(1), -9),
            (ldvt < ldvt_min.max(1), -11),
            (lwork < lwork_min && lwork != -1, -13),
        ];
        if let Some(&(_, code)) = bad.iter().find(|(b, _)| *b) {
            return code;
        }
        if lwork == -1 {
            *work = lwork_min as f64;
            return 0;
        }
        if m == 0 || n == 0 {
            return 0;
        }
        svd_into(
            dim(m),
            dim(n),
            a,
            dim(lda),
            s,
            (u, dim(ldu), job_u),
            (vt, dim(ldvt), job_vt),
        )
    });
}
