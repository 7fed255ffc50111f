//! H∞ norm of a stable LTI system `G(s) = C (sI − A)⁻¹ B` by the Hamiltonian method of Boyd,
//! Balakrishnan and Bruinsma/Steinbuch: `γ > ‖G‖∞` iff
//! `H(γ) = [[A, B Bᵀ/γ²], [−Cᵀ C, −Aᵀ]]` has no eigenvalue on the imaginary axis. Each step
//! evaluates σ_max(G(jω)) at the midpoints of the imaginary-eigenvalue frequencies, which
//! raises the lower bound quadratically. Independent of any LMI: it is the cross-check for the
//! bounded-real lemma.

use crate::SynthError;
use nalgebra::{Complex, DMatrix};
use serde::{Deserialize, Serialize};
use tsmodel::linalg::{eigenvalues, spectral_abscissa};

/// The computed norm and where it peaks.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct HinfNorm {
    /// ‖G‖∞ (the lower bound of the final interval).
    pub gamma: f64,
    /// Upper bound of the final interval: `H(gamma_upper)` has no imaginary eigenvalue.
    pub gamma_upper: f64,
    /// Frequency (rad/s) where σ_max(G(jω)) reached `gamma`.
    pub peak_frequency: f64,
    /// Hamiltonian eigenvalue computations used.
    pub iterations: usize,
}

/// σ_max of `G(jω) = C (jωI − A)⁻¹ B`.
pub fn sigma_max(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>, omega: f64) -> Option<f64> {
    let n = a.nrows();
    let m = DMatrix::from_fn(n, n, |i, j| {
        Complex::new(-a[(i, j)], if i == j { omega } else { 0.0 })
    });
    let bc = b.map(|v| Complex::new(v, 0.0));
    let x = m.lu().solve(&bc)?;
    let g = c.map(|v| Complex::new(v, 0.0)) * x;
    Some(g.singular_values().max())
}

/// ‖G‖∞ to relative accuracy `rel_tol` (e.g. 1e-9). `A` must be Hurwitz.
pub fn hinf_norm(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    rel_tol: f64,
) -> Result<HinfNorm, SynthError> {
    const STEP: &str = "H∞ norm (Hamiltonian)";
    let n = a.nrows();
    if !a.is_square() || b.nrows() != n || c.ncols() != n || n == 0 {
        return Err(SynthError::Dimension {
            step: STEP.into(),
            what: format!(
                "A {}×{}, B {}×{}, C {}×{} do not fit",
                a.nrows(),
                a.ncols(),
                b.nrows(),
                b.ncols(),
                c.nrows(),
                c.ncols()
            ),
        });
    }
    let abscissa = spectral_abscissa(a).ok_or_else(|| SynthError::Eigen {
        step: STEP.into(),
        what: "A".into(),
    })?;
    if abscissa >= 0.0 {
        return Err(SynthError::Invalid {
            step: STEP.into(),
            what: format!("A is not Hurwitz (spectral abscissa {abscissa:.3e})"),
        });
    }
    let sing = || SynthError::Singular {
        step: STEP.into(),
        what: "jωI − A".into(),
    };
    // Initial lower bound: DC gain and the gains at the natural frequencies of A.
    let mut candidates = vec![0.0];
    for z in eigenvalues(a).ok_or_else(|| SynthError::Eigen {
        step: STEP.into(),
        what: "A".into(),
    })? {
        candidates.push(z.norm());
        candidates.push(z.im.abs());
    }
    let (mut gamma_lo, mut peak) = (0.0f64, 0.0);
    for w in candidates {
        let s = sigma_max(a, b, c, w).ok_or_else(sing)?;
        if s > gamma_lo {
            gamma_lo = s;
            peak = w;
        }
    }
    if gamma_lo == 0.0 {
        return Ok(HinfNorm {
            gamma: 0.0,
            gamma_upper: 0.0,
            peak_frequency: 0.0,
            iterations: 0,
        });
    }
    let bbt = b * b.transpose();
    let ctc = c.transpose() * c;
    let mut iterations = 0;
    loop {
        let gamma = (1.0 + 2.0 * rel_tol) * gamma_lo;
        let mut h = DMatrix::zeros(2 * n, 2 * n);
        h.view_mut((0, 0), (n, n)).copy_from(a);
        h.view_mut((0, n), (n, n))
            .copy_from(&(&bbt / (gamma * gamma)));
        h.view_mut((n, 0), (n, n)).copy_from(&(-&ctc));
        h.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
        iterations += 1;
        let ev = eigenvalues(&h).ok_or_else(|| SynthError::Eigen {
            step: STEP.into(),
            what: "the Hamiltonian".into(),
        })?;
        let scale = 1.0 + h.amax();
        let mut omegas: Vec<f64> = ev
            .iter()
            .filter(|z| z.re.abs() <= 1e-8 * scale && z.im >= 0.0)
            .map(|z| z.im)
            .collect();
        omegas.sort_by(f64::total_cmp);
        omegas.dedup_by(|x, y| (*x - *y).abs() <= 1e-10 * (1.0 + y.abs()));
        if omegas.is_empty() || iterations >= 60 {
            return Ok(HinfNorm {
                gamma: gamma_lo,
                gamma_upper: gamma,
                peak_frequency: peak,
                iterations,
            });
        }
        let probes: Vec<f64> = if omegas.len() == 1 {
            omegas.clone()
        } else {
            omegas.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect()
        };
        let before = gamma_lo;
        for w in probes {
            let s = sigma_max(a, b, c, w).ok_or_else(sing)?;
            if s > gamma_lo {
                gamma_lo = s;
                peak = w;
            }
        }
        if gamma_lo <= before {
            // Imaginary eigenvalues at (1 + 2 tol) γ_lo but no frequency beats γ_lo: the
            // remaining gap is below the eigenvalue accuracy.
            return Ok(HinfNorm {
                gamma: gamma_lo,
                gamma_upper: gamma,
                peak_frequency: peak,
                iterations,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_lag_has_dc_peak() {
        // G(s) = 3 / (s + 2): ‖G‖∞ = 1.5 at ω = 0
        let a = DMatrix::from_element(1, 1, -2.0);
        let h = hinf_norm(
            &a,
            &DMatrix::from_element(1, 1, 3.0),
            &DMatrix::from_element(1, 1, 1.0),
            1e-10,
        )
        .unwrap();
        assert!((h.gamma - 1.5).abs() < 1e-9);
    }

    #[test]
    fn lightly_damped_oscillator_peaks_at_resonance() {
        // G(s) = ω0² / (s² + 2ζω0 s + ω0²): peak 1/(2ζ√(1−ζ²))
        let (w0, z) = (3.0, 0.05);
        let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -w0 * w0, -2.0 * z * w0]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, w0 * w0]);
        let c = DMatrix::from_row_slice(1, 2, &[1.0, 0.0]);
        let h = hinf_norm(&a, &b, &c, 1e-10).unwrap();
        let want = 1.0 / (2.0 * z * (1.0 - z * z).sqrt());
        assert!(
            (h.gamma - want).abs() / want < 1e-8,
            "{} vs {want}",
            h.gamma
        );
        assert!((h.peak_frequency - w0 * (1.0 - 2.0 * z * z).sqrt()).abs() < 1e-3);
    }

    #[test]
    fn unstable_a_is_rejected() {
        let a = DMatrix::from_element(1, 1, 0.5);
        let one = DMatrix::from_element(1, 1, 1.0);
        assert!(matches!(
            hinf_norm(&a, &one, &one, 1e-9),
            Err(SynthError::Invalid { .. })
        ));
    }
}
