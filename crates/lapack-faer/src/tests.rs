//! Every routine against a naive reference, on random matrices stored with leading dimensions
//! larger than their row counts (the padding is filled with a sentinel that must survive).

use crate::routines::*;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

const PAD: f64 = -777.0;

/// A column-major `rows × cols` matrix stored with leading dimension `ld`, padding = PAD.
#[derive(Clone, Debug)]
struct Stored {
    rows: usize,
    cols: usize,
    ld: usize,
    data: Vec<f64>,
}

impl Stored {
    fn random(rng: &mut StdRng, rows: usize, cols: usize, ld: usize) -> Self {
        let mut data = vec![PAD; ld * cols.max(1)];
        for j in 0..cols {
            for i in 0..rows {
                data[i + j * ld] = rng.random_range(-1.0..1.0);
            }
        }
        Self {
            rows,
            cols,
            ld,
            data,
        }
    }
    fn filled(rows: usize, cols: usize, ld: usize, v: f64) -> Self {
        let mut s = Self {
            rows,
            cols,
            ld,
            data: vec![PAD; ld * cols.max(1)],
        };
        for j in 0..cols {
            for i in 0..rows {
                s.data[i + j * ld] = v;
            }
        }
        s
    }
    fn at(&self, i: usize, j: usize) -> f64 {
        self.data[i + j * self.ld]
    }
    fn set(&mut self, i: usize, j: usize, v: f64) {
        self.data[i + j * self.ld] = v;
    }
    fn padding_intact(&self) -> bool {
        (0..self.cols).all(|j| (self.rows..self.ld).all(|i| self.data[i + j * self.ld] == PAD))
    }
    fn t(&self) -> Dense {
        Dense::from_fn(self.cols, self.rows, |i, j| self.at(j, i))
    }
    fn dense(&self) -> Dense {
        Dense::from_fn(self.rows, self.cols, |i, j| self.at(i, j))
    }
    fn ld_i32(&self) -> i32 {
        self.ld as i32
    }
}

/// Plain dense matrix for the reference computations.
#[derive(Clone, Debug)]
struct Dense {
    rows: usize,
    cols: usize,
    v: Vec<f64>,
}

impl Dense {
    fn from_fn(rows: usize, cols: usize, f: impl Fn(usize, usize) -> f64) -> Self {
        let mut v = vec![0.0; rows * cols];
        for i in 0..rows {
            for j in 0..cols {
                v[i * cols + j] = f(i, j);
            }
        }
        Self { rows, cols, v }
    }
    fn at(&self, i: usize, j: usize) -> f64 {
        self.v[i * self.cols + j]
    }
    fn mul(&self, o: &Dense) -> Dense {
        assert_eq!(self.cols, o.rows);
        Dense::from_fn(self.rows, o.cols, |i, j| {
            (0..self.cols).map(|k| self.at(i, k) * o.at(k, j)).sum()
        })
    }
    fn t(&self) -> Dense {
        Dense::from_fn(self.cols, self.rows, |i, j| self.at(j, i))
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

fn rng() -> StdRng {
    StdRng::seed_from_u64(20140421)
}

fn sym_from_upper(s: &Stored, side: u8) -> Dense {
    Dense::from_fn(s.rows, s.rows, |i, j| {
        let (r, c) = if side == b'U' {
            (i.min(j), i.max(j))
        } else {
            (i.max(j), i.min(j))
        };
        s.at(r, c)
    })
}

#[test]
fn dgemm_all_transposes_and_leading_dimensions() {
    let mut rng = rng();
    for &(ta, tb) in &[
        (b'N', b'N'),
        (b'T', b'N'),
        (b'N', b'T'),
        (b'T', b'T'),
        (b'C', b'n'),
    ] {
        let (m, n, k) = (5, 4, 3);
        let a = if ta == b'N' {
            Stored::random(&mut rng, m, k, m + 2)
        } else {
            Stored::random(&mut rng, k, m, k + 3)
        };
        let b = if tb.eq_ignore_ascii_case(&b'N') {
            Stored::random(&mut rng, k, n, k + 1)
        } else {
            Stored::random(&mut rng, n, k, n + 2)
        };
        let mut c = Stored::random(&mut rng, m, n, m + 1);
        let opa = if ta == b'N' { a.dense() } else { a.t() };
        let opb = if tb.eq_ignore_ascii_case(&b'N') {
            b.dense()
        } else {
            b.t()
        };
        let want = opa.mul(&opb);
        let c0 = c.clone();
        let (alpha, beta) = (0.7, -1.3);
        unsafe {
            dgemm_(
                &ta,
                &tb,
                &(m as i32),
                &(n as i32),
                &(k as i32),
                &alpha,
                a.data.as_ptr(),
                &a.ld_i32(),
                b.data.as_ptr(),
                &b.ld_i32(),
                &beta,
                c.data.as_mut_ptr(),
                &c.ld_i32(),
            );
        }
        for i in 0..m {
            for j in 0..n {
                assert!(close(
                    c.at(i, j),
                    alpha * want.at(i, j) + beta * c0.at(i, j),
                    1e-12
                ));
            }
        }
        assert!(c.padding_intact());
    }
}

#[test]
fn beta_zero_never_reads_the_output() {
    let mut rng = rng();
    let (m, n, k) = (4, 3, 2);
    let a = Stored::random(&mut rng, m, k, m);
    let b = Stored::random(&mut rng, k, n, k);
    let mut c = Stored::filled(m, n, m + 1, f64::NAN);
    let (alpha, beta) = (1.0, 0.0);
    unsafe {
        dgemm_(
            &b'N',
            &b'N',
            &(m as i32),
            &(n as i32),
            &(k as i32),
            &alpha,
            a.data.as_ptr(),
            &a.ld_i32(),
            b.data.as_ptr(),
            &b.ld_i32(),
            &beta,
            c.data.as_mut_ptr(),
            &c.ld_i32(),
        );
    }
    let want = a.dense().mul(&b.dense());
    for i in 0..m {
        for j in 0..n {
            assert!(close(c.at(i, j), want.at(i, j), 1e-12));
        }
    }
    // gemv, symv, syrk, syr2k with beta = 0 and NaN outputs
    let x = [0.5, -0.25, 1.0];
    let mut y = [f64::NAN; 4];
    let sq = Stored::random(&mut rng, 3, 3, 3);
    unsafe {
        dgemv_(
            &b'N',
            &4,
            &3,
            &1.0,
            Stored::random(&mut rng, 4, 3, 4).data.as_ptr(),
            &4,
            x.as_ptr(),
            &1,
            &0.0,
            y.as_mut_ptr(),
            &1,
        );
    }
    assert!(y.iter().all(|v| v.is_finite()));
    let mut y3 = [f64::NAN; 3];
    unsafe {
        dsymv_(
            &b'U',
            &3,
            &1.0,
            sq.data.as_ptr(),
            &3,
            x.as_ptr(),
            &1,
            &0.0,
            y3.as_mut_ptr(),
            &1,
        )
    };
    assert!(y3.iter().all(|v| v.is_finite()));
    for uplo in [b'U', b'L'] {
        let mut cs = Stored::filled(3, 3, 4, f64::NAN);
        unsafe {
            dsyrk_(
                &uplo,
                &b'N',
                &3,
                &3,
                &1.0,
                sq.data.as_ptr(),
                &3,
                &0.0,
                cs.data.as_mut_ptr(),
                &4,
            )
        };
        for j in 0..3 {
            for i in 0..3 {
                let in_tri = if uplo == b'U' { i <= j } else { i >= j };
                assert_eq!(cs.at(i, j).is_finite(), in_tri, "syrk beta=0 ({i},{j})");
            }
        }
        let mut cs = Stored::filled(3, 3, 4, f64::NAN);
        unsafe {
            dsyr2k_(
                &uplo,
                &b'T',
                &3,
                &3,
                &1.0,
                sq.data.as_ptr(),
                &3,
                sq.data.as_ptr(),
                &3,
                &0.0,
                cs.data.as_mut_ptr(),
                &4,
            )
        };
        assert!(cs.at(1, 1).is_finite());
    }
}

#[test]
fn dgemv_with_strides_and_negative_increments() {
    let mut rng = rng();
    let (m, n) = (5, 3);
    let a = Stored::random(&mut rng, m, n, m + 2);
    for &(trans, incx, incy) in &[(b'N', 1, 1), (b'N', 2, -1), (b'T', -2, 3), (b'T', 1, -2)] {
        let (lenx, leny) = if trans == b'N' { (n, m) } else { (m, n) };
        let x: Vec<f64> = (0..lenx * 3).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut y: Vec<f64> = (0..leny * 3).map(|_| rng.random_range(-1.0..1.0)).collect();
        let y0 = y.clone();
        let el = |v: &[f64], i: usize, len: usize, inc: i32| {
            let s = inc.unsigned_abs() as usize;
            if inc > 0 {
                v[i * s]
            } else {
                v[(len - 1 - i) * s]
            }
        };
        let opa = if trans == b'N' { a.dense() } else { a.t() };
        let (alpha, beta) = (-0.4, 0.9);
        unsafe {
            dgemv_(
                &trans,
                &(m as i32),
                &(n as i32),
                &alpha,
                a.data.as_ptr(),
                &a.ld_i32(),
                x.as_ptr(),
                &incx,
                &beta,
                y.as_mut_ptr(),
                &incy,
            )
        };
        for i in 0..leny {
            let ax: f64 = (0..lenx)
                .map(|k| opa.at(i, k) * el(&x, k, lenx, incx))
                .sum();
            assert!(close(
                el(&y, i, leny, incy),
                alpha * ax + beta * el(&y0, i, leny, incy),
                1e-12
            ));
        }
    }
}

#[test]
fn dsymv_reads_only_its_triangle() {
    let mut rng = rng();
    let n = 4;
    for uplo in [b'U', b'L'] {
        let mut a = Stored::random(&mut rng, n, n, n + 1);
        let full = sym_from_upper(&a, uplo);
        // poison the other triangle: the result must not change
        for j in 0..n {
            for i in 0..n {
                let other = if uplo == b'U' { i > j } else { i < j };
                if other {
                    a.set(i, j, f64::NAN);
                }
            }
        }
        let x = [1.0, -2.0, 0.5, 3.0];
        let mut y = [0.1, 0.2, 0.3, 0.4];
        let y0 = y;
        unsafe {
            dsymv_(
                &uplo,
                &(n as i32),
                &2.0,
                a.data.as_ptr(),
                &a.ld_i32(),
                x.as_ptr(),
                &1,
                &0.5,
                y.as_mut_ptr(),
                &1,
            )
        };
        for i in 0..n {
            let ax: f64 = (0..n).map(|k| full.at(i, k) * x[k]).sum();
            assert!(close(y[i], 2.0 * ax + 0.5 * y0[i], 1e-12));
        }
    }
}

#[test]
fn dsyrk_and_dsyr2k_update_only_uplo_triangle() {
    let mut rng = rng();
    let (n, k) = (5, 3);
    for uplo in [b'U', b'L'] {
        for trans in [b'N', b'T'] {
            let a = if trans == b'N' {
                Stored::random(&mut rng, n, k, n + 2)
            } else {
                Stored::random(&mut rng, k, n, k + 1)
            };
            let b = if trans == b'N' {
                Stored::random(&mut rng, n, k, n + 1)
            } else {
                Stored::random(&mut rng, k, n, k + 2)
            };
            let (opa, opb) = if trans == b'N' {
                (a.dense(), b.dense())
            } else {
                (a.t(), b.t())
            };
            let (alpha, beta) = (1.5, -0.5);

            let mut c = Stored::random(&mut rng, n, n, n + 3);
            let c0 = c.clone();
            unsafe {
                dsyrk_(
                    &uplo,
                    &trans,
                    &(n as i32),
                    &(k as i32),
                    &alpha,
                    a.data.as_ptr(),
                    &a.ld_i32(),
                    &beta,
                    c.data.as_mut_ptr(),
                    &c.ld_i32(),
                )
            };
            let aat = opa.mul(&opa.t());
            for j in 0..n {
                for i in 0..n {
                    let in_tri = if uplo == b'U' { i <= j } else { i >= j };
                    let want = if in_tri {
                        alpha * aat.at(i, j) + beta * c0.at(i, j)
                    } else {
                        c0.at(i, j)
                    };
                    assert!(
                        close(c.at(i, j), want, 1e-12),
                        "syrk {uplo} {trans} ({i},{j})"
                    );
                }
            }
            assert!(c.padding_intact());

            let mut c = Stored::random(&mut rng, n, n, n + 1);
            let c0 = c.clone();
            unsafe {
                dsyr2k_(
                    &uplo,
                    &trans,
                    &(n as i32),
                    &(k as i32),
                    &alpha,
                    a.data.as_ptr(),
                    &a.ld_i32(),
                    b.data.as_ptr(),
                    &b.ld_i32(),
                    &beta,
                    c.data.as_mut_ptr(),
                    &c.ld_i32(),
                )
            };
            let abt = opa.mul(&opb.t());
            for j in 0..n {
                for i in 0..n {
                    let in_tri = if uplo == b'U' { i <= j } else { i >= j };
                    let sym = abt.at(i, j) + abt.at(j, i);
                    let want = if in_tri {
                        alpha * sym + beta * c0.at(i, j)
                    } else {
                        c0.at(i, j)
                    };
                    assert!(
                        close(c.at(i, j), want, 1e-12),
                        "syr2k {uplo} {trans} ({i},{j})"
                    );
                }
            }
        }
    }
}

fn random_spd(rng: &mut StdRng, n: usize, ld: usize) -> Stored {
    let g = Stored::random(rng, n, n, n).dense();
    let spd = g.mul(&g.t());
    let mut s = Stored::filled(n, n, ld, 0.0);
    for i in 0..n {
        for j in 0..n {
            s.set(i, j, spd.at(i, j) + if i == j { n as f64 } else { 0.0 });
        }
    }
    s
}

#[test]
fn dpotrf_factors_and_leaves_other_triangle_untouched() {
    let mut rng = rng();
    let n = 6;
    for uplo in [b'L', b'U'] {
        let a0 = random_spd(&mut rng, n, n + 2);
        let mut a = a0.clone();
        let mut info = -99;
        unsafe {
            dpotrf_(
                &uplo,
                &(n as i32),
                a.data.as_mut_ptr(),
                &a.ld_i32(),
                &mut info,
            )
        };
        assert_eq!(info, 0);
        // reconstruct
        let f = Dense::from_fn(n, n, |i, j| match uplo {
            b'L' if i >= j => a.at(i, j),
            b'U' if i <= j => a.at(i, j),
            _ => 0.0,
        });
        let rec = if uplo == b'L' {
            f.mul(&f.t())
        } else {
            f.t().mul(&f)
        };
        for i in 0..n {
            for j in 0..n {
                assert!(close(rec.at(i, j), a0.at(i, j), 1e-12));
                let other = if uplo == b'L' { i < j } else { i > j };
                if other {
                    assert_eq!(
                        a.at(i, j),
                        a0.at(i, j),
                        "other triangle changed at ({i},{j})"
                    );
                }
            }
        }
        assert!(a.padding_intact());

        // dpotrs with the factor
        let nrhs = 3;
        let b0 = Stored::random(&mut rng, n, nrhs, n + 1);
        let mut b = b0.clone();
        unsafe {
            dpotrs_(
                &uplo,
                &(n as i32),
                &(nrhs as i32),
                a.data.as_ptr(),
                &a.ld_i32(),
                b.data.as_mut_ptr(),
                &b.ld_i32(),
                &mut info,
            )
        };
        assert_eq!(info, 0);
        let ax = a0.dense().mul(&b.dense());
        for i in 0..n {
            for j in 0..nrhs {
                assert!(close(ax.at(i, j), b0.at(i, j), 1e-10));
            }
        }
    }
}

#[test]
fn dpotrf_reports_indefinite_matrix_through_info() {
    let mut a = [4.0, 2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0]; // leading 2x2 minor singular
    let mut info = 0;
    unsafe { dpotrf_(&b'L', &3, a.as_mut_ptr(), &3, &mut info) };
    assert_eq!(info, 2);
    let mut bad = [1.0];
    unsafe { dpotrf_(&b'X', &1, bad.as_mut_ptr(), &1, &mut info) };
    assert_eq!(info, -1);
    unsafe { dpotrf_(&b'L', &3, bad.as_mut_ptr(), &1, &mut info) };
    assert_eq!(info, -4);
}

#[test]
fn dsyevr_ascending_eigenpairs_and_workspace_query() {
    let mut rng = rng();
    let n = 7;
    for uplo in [b'U', b'L'] {
        let a0 = Stored::random(&mut rng, n, n, n + 2);
        let full = sym_from_upper(&a0, uplo);
        let ni = n as i32;
        // workspace query with length-1 buffers, as Clarabel does
        let mut work = [0.0f64; 1];
        let mut iwork = [0i32; 1];
        let (mut m, mut info) = (0, -5);
        let mut w = vec![0.0; n];
        let mut z = vec![PAD; (n + 1) * n];
        let mut isuppz = vec![0; 2 * n];
        let mut a = a0.clone();
        unsafe {
            dsyevr_(
                &b'V',
                &b'A',
                &uplo,
                &ni,
                a.data.as_mut_ptr(),
                &a.ld_i32(),
                &0.0,
                &0.0,
                &0,
                &0,
                &-1.0,
                &mut m,
                w.as_mut_ptr(),
                z.as_mut_ptr(),
                &(ni + 1),
                isuppz.as_mut_ptr(),
                work.as_mut_ptr(),
                &-1,
                iwork.as_mut_ptr(),
                &-1,
                &mut info,
            );
        }
        assert_eq!(info, 0);
        let (lwork, liwork) = (work[0] as i32, iwork[0]);
        assert!(lwork >= 26 * ni && liwork >= 10 * ni);
        let mut work = vec![0.0; lwork as usize];
        let mut iwork = vec![0; liwork as usize];
        unsafe {
            dsyevr_(
                &b'V',
                &b'A',
                &uplo,
                &ni,
                a.data.as_mut_ptr(),
                &a.ld_i32(),
                &0.0,
                &0.0,
                &0,
                &0,
                &-1.0,
                &mut m,
                w.as_mut_ptr(),
                z.as_mut_ptr(),
                &(ni + 1),
                isuppz.as_mut_ptr(),
                work.as_mut_ptr(),
                &lwork,
                iwork.as_mut_ptr(),
                &liwork,
                &mut info,
            );
        }
        assert_eq!((info, m), (0, ni));
        assert!(w.windows(2).all(|p| p[0] <= p[1]), "not ascending: {w:?}");
        for c in 0..n {
            let v: Vec<f64> = (0..n).map(|r| z[r + c * (n + 1)]).collect();
            let norm: f64 = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            assert!(close(norm, 1.0, 1e-12));
            for r in 0..n {
                let av: f64 = (0..n).map(|k| full.at(r, k) * v[k]).sum();
                assert!((av - w[c] * v[r]).abs() < 1e-11);
            }
            assert_eq!(z[n + c * (n + 1)], PAD, "padding of z overwritten");
        }
        // eigenvalues only, and index range
        let mut a = a0.clone();
        let mut w2 = vec![0.0; n];
        unsafe {
            dsyevr_(
                &b'N',
                &b'I',
                &uplo,
                &ni,
                a.data.as_mut_ptr(),
                &a.ld_i32(),
                &0.0,
                &0.0,
                &2,
                &4,
                &-1.0,
                &mut m,
                w2.as_mut_ptr(),
                z.as_mut_ptr(),
                &1,
                isuppz.as_mut_ptr(),
                work.as_mut_ptr(),
                &lwork,
                iwork.as_mut_ptr(),
                &liwork,
                &mut info,
            );
        }
        assert_eq!((info, m), (0, 3));
        for i in 0..3 {
            assert!(close(w2[i], w[i + 1], 1e-12));
        }
    }
}

#[test]
fn dsyevr_rejects_bad_arguments_with_negative_info() {
    let mut a = [1.0; 4];
    let (mut m, mut info) = (0, 0);
    let mut w = [0.0; 2];
    let mut z = [0.0; 4];
    let mut isuppz = [0; 4];
    let mut work = [0.0; 52];
    let mut iwork = [0; 20];
    unsafe {
        dsyevr_(
            &b'Q',
            &b'A',
            &b'U',
            &2,
            a.as_mut_ptr(),
            &2,
            &0.0,
            &0.0,
            &0,
            &0,
            &-1.0,
            &mut m,
            w.as_mut_ptr(),
            z.as_mut_ptr(),
            &2,
            isuppz.as_mut_ptr(),
            work.as_mut_ptr(),
            &52,
            iwork.as_mut_ptr(),
            &20,
            &mut info,
        );
    }
    assert_eq!(info, -1);
    unsafe {
        dsyevr_(
            &b'V',
            &b'A',
            &b'U',
            &2,
            a.as_mut_ptr(),
            &2,
            &0.0,
            &0.0,
            &0,
            &0,
            &-1.0,
            &mut m,
            w.as_mut_ptr(),
            z.as_mut_ptr(),
            &2,
            isuppz.as_mut_ptr(),
            work.as_mut_ptr(),
            &3,
            iwork.as_mut_ptr(),
            &20,
            &mut info,
        );
    }
    assert_eq!(info, -18);
}

fn check_svd(m: usize, n: usize, a0: &Stored, s: &[f64], u: &Dense, vt: &Dense) {
    let k = m.min(n);
    assert!(
        s.windows(2).all(|p| p[0] >= p[1]),
        "singular values not descending: {s:?}"
    );
    let us = Dense::from_fn(m, k, |i, j| u.at(i, j) * s[j]);
    let rec = us.mul(&Dense::from_fn(k, n, |i, j| vt.at(i, j)));
    for i in 0..m {
        for j in 0..n {
            assert!((rec.at(i, j) - a0.at(i, j)).abs() < 1e-11);
        }
    }
}

#[test]
fn dgesdd_and_dgesvd_thin_full_and_values_only() {
    let mut rng = rng();
    for &(m, n) in &[(6usize, 4usize), (4, 6), (5, 5)] {
        let k = m.min(n);
        let a0 = Stored::random(&mut rng, m, n, m + 2);
        let (mi, ni) = (m as i32, n as i32);
        for job in [b'S', b'A'] {
            let ucols = if job == b'A' { m } else { k };
            let vrows = if job == b'A' { n } else { k };
            let (ldu, ldvt) = (m + 1, vrows + 2);
            let mut s = vec![0.0; k];
            let mut u = vec![PAD; ldu * ucols];
            let mut vt = vec![PAD; ldvt * n];
            let mut work = [0.0; 1];
            let mut iwork = vec![0; 8 * k];
            let mut info = -1;
            let mut a = a0.clone();
            unsafe {
                dgesdd_(
                    &job,
                    &mi,
                    &ni,
                    a.data.as_mut_ptr(),
                    &a.ld_i32(),
                    s.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &(ldu as i32),
                    vt.as_mut_ptr(),
                    &(ldvt as i32),
                    work.as_mut_ptr(),
                    &-1,
                    iwork.as_mut_ptr(),
                    &mut info,
                )
            };
            assert_eq!(info, 0);
            let lwork = work[0] as i32;
            let mut work = vec![0.0; lwork as usize];
            unsafe {
                dgesdd_(
                    &job,
                    &mi,
                    &ni,
                    a.data.as_mut_ptr(),
                    &a.ld_i32(),
                    s.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &(ldu as i32),
                    vt.as_mut_ptr(),
                    &(ldvt as i32),
                    work.as_mut_ptr(),
                    &lwork,
                    iwork.as_mut_ptr(),
                    &mut info,
                )
            };
            assert_eq!(info, 0);
            let ud = Dense::from_fn(m, ucols, |i, j| u[i + j * ldu]);
            let vd = Dense::from_fn(vrows, n, |i, j| vt[i + j * ldvt]);
            check_svd(m, n, &a0, &s, &ud, &vd);

            // dgesvd, same job for both
            let mut s2 = vec![0.0; k];
            let mut a = a0.clone();
            let mut u = vec![PAD; ldu * ucols];
            let mut vt = vec![PAD; ldvt * n];
            let mut work = [0.0; 1];
            unsafe {
                dgesvd_(
                    &job,
                    &job,
                    &mi,
                    &ni,
                    a.data.as_mut_ptr(),
                    &a.ld_i32(),
                    s2.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &(ldu as i32),
                    vt.as_mut_ptr(),
                    &(ldvt as i32),
                    work.as_mut_ptr(),
                    &-1,
                    &mut info,
                )
            };
            assert_eq!(info, 0);
            let lwork = work[0] as i32;
            let mut work = vec![0.0; lwork as usize];
            unsafe {
                dgesvd_(
                    &job,
                    &job,
                    &mi,
                    &ni,
                    a.data.as_mut_ptr(),
                    &a.ld_i32(),
                    s2.as_mut_ptr(),
                    u.as_mut_ptr(),
                    &(ldu as i32),
                    vt.as_mut_ptr(),
                    &(ldvt as i32),
                    work.as_mut_ptr(),
                    &lwork,
                    &mut info,
                )
            };
            assert_eq!(info, 0);
            let ud = Dense::from_fn(m, ucols, |i, j| u[i + j * ldu]);
            let vd = Dense::from_fn(vrows, n, |i, j| vt[i + j * ldvt]);
            check_svd(m, n, &a0, &s2, &ud, &vd);
            for i in 0..k {
                assert!(close(s[i], s2[i], 1e-12));
            }
        }
        // values only: Frobenius norm identity
        let mut a = a0.clone();
        let mut s = vec![0.0; k];
        let mut work = vec![0.0; 1000];
        let mut iwork = vec![0; 8 * k];
        let mut info = -1;
        let mut dummy = [0.0; 1];
        let mut dummy2 = [0.0; 1];
        unsafe {
            dgesdd_(
                &b'N',
                &mi,
                &ni,
                a.data.as_mut_ptr(),
                &a.ld_i32(),
                s.as_mut_ptr(),
                dummy.as_mut_ptr(),
                &1,
                dummy2.as_mut_ptr(),
                &1,
                work.as_mut_ptr(),
                &1000,
                iwork.as_mut_ptr(),
                &mut info,
            )
        };
        assert_eq!(info, 0);
        let fro: f64 = a0.dense().v.iter().map(|x| x * x).sum();
        assert!(close(s.iter().map(|x| x * x).sum::<f64>(), fro, 1e-12));
    }
}

#[test]
fn dgesv_solves_and_returns_lapack_pivots() {
    let mut rng = rng();
    let n = 6;
    let a0 = Stored::random(&mut rng, n, n, n + 1);
    let b0 = Stored::random(&mut rng, n, 2, n + 3);
    let (mut a, mut b) = (a0.clone(), b0.clone());
    let mut ipiv = vec![0; n];
    let mut info = -1;
    unsafe {
        dgesv_(
            &(n as i32),
            &2,
            a.data.as_mut_ptr(),
            &a.ld_i32(),
            ipiv.as_mut_ptr(),
            b.data.as_mut_ptr(),
            &b.ld_i32(),
            &mut info,
        )
    };
    assert_eq!(info, 0);
    let ax = a0.dense().mul(&b.dense());
    for i in 0..n {
        for j in 0..2 {
            assert!(close(ax.at(i, j), b0.at(i, j), 1e-10));
        }
    }
    // L U equals A with the interchanges ipiv applied in order (LAPACK's convention)
    let mut pa = a0.dense();
    for (i, &p) in ipiv.iter().enumerate() {
        let p = p as usize - 1;
        assert!(p >= i && p < n, "ipiv[{i}] = {} out of range", p + 1);
        for j in 0..n {
            pa.v.swap(i * n + j, p * n + j);
        }
    }
    let l = Dense::from_fn(n, n, |i, j| {
        if i == j {
            1.0
        } else if i > j {
            a.at(i, j)
        } else {
            0.0
        }
    });
    let u = Dense::from_fn(n, n, |i, j| if i <= j { a.at(i, j) } else { 0.0 });
    let lu = l.mul(&u);
    for i in 0..n {
        for j in 0..n {
            assert!((lu.at(i, j) - pa.at(i, j)).abs() < 1e-12);
        }
    }
    // partial pivoting: |L| <= 1
    assert!((0..n).all(|i| (0..i).all(|j| a.at(i, j).abs() <= 1.0 + 1e-15)));
}

#[test]
fn dgesv_singular_matrix_reports_info() {
    let mut a = [1.0, 2.0, 2.0, 4.0];
    let mut b = [1.0, 1.0];
    let mut ipiv = [0; 2];
    let mut info = 0;
    unsafe {
        dgesv_(
            &2,
            &1,
            a.as_mut_ptr(),
            &2,
            ipiv.as_mut_ptr(),
            b.as_mut_ptr(),
            &2,
            &mut info,
        )
    };
    assert_eq!(info, 2);
    unsafe {
        dgesv_(
            &-1,
            &1,
            a.as_mut_ptr(),
            &2,
            ipiv.as_mut_ptr(),
            b.as_mut_ptr(),
            &2,
            &mut info,
        )
    };
    assert_eq!(info, -1);
}
