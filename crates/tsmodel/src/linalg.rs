//! Small dense linear-algebra helpers shared downstream (eigenvalues of non-symmetric
//! matrices, ranks, null spaces), on nalgebra.

use nalgebra::{Complex, DMatrix};
use serde::{Deserialize, Serialize};

/// One eigenvalue as `(re, im)`, the JSON form scripts read.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Eigenvalue {
    /// Real part.
    pub re: f64,
    /// Imaginary part.
    pub im: f64,
}

/// Eigenvalues of a real square matrix via the real Schur form, sorted by real part
/// (descending) then imaginary part. `None` if the QR iteration does not converge or the matrix
/// holds non-finite numbers.
pub fn eigenvalues(m: &DMatrix<f64>) -> Option<Vec<Complex<f64>>> {
    if !m.is_square() || m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    if m.nrows() == 0 {
        return Some(Vec::new());
    }
    let schur = m.clone().try_schur(f64::EPSILON, 10_000)?;
    let mut ev: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    ev.sort_by(|a, b| b.re.total_cmp(&a.re).then(a.im.total_cmp(&b.im)));
    Some(ev)
}

/// Eigenvalues as `(re, im)` records; `None` as in [`eigenvalues`].
pub fn eigenvalue_records(m: &DMatrix<f64>) -> Option<Vec<Eigenvalue>> {
    eigenvalues(m).map(|v| {
        v.into_iter()
            .map(|z| Eigenvalue { re: z.re, im: z.im })
            .collect()
    })
}

/// Largest real part of the eigenvalues (the spectral abscissa).
pub fn spectral_abscissa(m: &DMatrix<f64>) -> Option<f64> {
    eigenvalues(m).map(|v| v.iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max))
}

/// Numerical rank: singular values above `tol · σ_max · max(rows, cols)`.
pub fn rank(m: &DMatrix<f64>, tol: f64) -> usize {
    if m.is_empty() {
        return 0;
    }
    let s = m.clone().svd(false, false).singular_values;
    let smax = s.max();
    let cut = tol * smax * m.nrows().max(m.ncols()) as f64;
    s.iter().filter(|&&v| v > cut && v > 0.0).count()
}

/// Orthonormal basis of the left null space of `m` (rows `u` with `u m = 0`), as the rows of
/// the returned matrix.
pub fn left_null_space(m: &DMatrix<f64>, tol: f64) -> DMatrix<f64> {
    let (p, _) = m.shape();
    let r = rank(m, tol);
    if r == p {
        return DMatrix::zeros(0, p);
    }
    // Full SVD of mᵀ m' trick: the last p − r left singular vectors of m span its left null space.
    let padded = if m.ncols() < p {
        let mut z = DMatrix::zeros(p, p);
        z.view_mut((0, 0), (p, m.ncols())).copy_from(m);
        z
    } else {
        m.clone()
    };
    let svd = padded.svd(true, false);
    let u = svd.u.expect("requested U");
    // nalgebra does not sort singular values; order the columns by σ descending.
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let rows: Vec<_> = order[r..]
        .iter()
        .map(|&k| u.column(k).transpose())
        .collect();
    DMatrix::from_rows(&rows)
}

/// Moore–Penrose pseudo-inverse (SVD based).
pub fn pseudo_inverse(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    m.clone().pseudo_inverse(1e-12 * m.amax().max(1.0)).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenvalues_of_rotation_and_triangular() {
        let r = DMatrix::from_row_slice(2, 2, &[0.0, -2.0, 2.0, 0.0]);
        let ev = eigenvalues(&r).unwrap();
        assert!((ev[0].im + 2.0).abs() < 1e-12 && (ev[1].im - 2.0).abs() < 1e-12);
        let t = DMatrix::from_row_slice(3, 3, &[1.0, 5.0, 2.0, 0.0, -3.0, 1.0, 0.0, 0.0, 0.5]);
        let re: Vec<f64> = eigenvalues(&t).unwrap().iter().map(|z| z.re).collect();
        assert_eq!(re, vec![1.0, 0.5, -3.0]);
        let mut bad = t.clone();
        bad[(0, 0)] = f64::NAN;
        assert!(eigenvalues(&bad).is_none());
    }

    #[test]
    fn left_null_space_annihilates() {
        let d = DMatrix::from_row_slice(3, 1, &[1.0, 0.0, 0.0]);
        let u = left_null_space(&d, 1e-12);
        assert_eq!(u.shape(), (2, 3));
        assert!((&u * &d).amax() < 1e-12);
        assert!((&u * u.transpose() - DMatrix::identity(2, 2)).amax() < 1e-12);
        assert_eq!(left_null_space(&DMatrix::identity(2, 2), 1e-12).nrows(), 0);
        assert_eq!(
            rank(&DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 1.0]), 1e-12),
            1
        );
    }
}
