//! The T–S plant class of METHOD.md §1:
//! `ẋ = Σ_i μ_i(ξ) (A_i x + B_i u) + B_d d`, `y = C x + D_f f`.

use crate::membership::RuleBase;
use crate::TsError;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A T–S model with a common output map. Shapes are checked once, at construction.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TsModel {
    /// Vertex state matrices A_i (n × n).
    #[serde(rename = "A", with = "crate::rows::list")]
    pub a: Vec<DMatrix<f64>>,
    /// Vertex input matrices B_i (n × m).
    #[serde(rename = "B", with = "crate::rows::list")]
    pub b: Vec<DMatrix<f64>>,
    /// Output matrix C (p × n), common to all rules.
    #[serde(rename = "C", with = "crate::rows")]
    pub c: DMatrix<f64>,
    /// Disturbance matrix B_d (n × n_d).
    #[serde(rename = "Bd", with = "crate::rows")]
    pub bd: DMatrix<f64>,
    /// Sensor-fault matrix D_f (p × s), full column rank.
    #[serde(rename = "Df", with = "crate::rows")]
    pub df: DMatrix<f64>,
    /// Memberships of the scalar premise ξ.
    pub rules: RuleBase,
}

fn finite(m: &DMatrix<f64>) -> bool {
    m.iter().all(|v| v.is_finite())
}

impl TsModel {
    /// Builds a model, checking every shape and number.
    pub fn new(
        a: Vec<DMatrix<f64>>,
        b: Vec<DMatrix<f64>>,
        c: DMatrix<f64>,
        bd: DMatrix<f64>,
        df: DMatrix<f64>,
        rules: RuleBase,
    ) -> Result<Self, TsError> {
        let r = rules.rules();
        if a.len() != r || b.len() != r {
            return Err(TsError::Dimension(format!(
                "{r} rules but {} A_i and {} B_i",
                a.len(),
                b.len()
            )));
        }
        let n = a[0].nrows();
        let m = b[0].ncols();
        for (i, (ai, bi)) in a.iter().zip(&b).enumerate() {
            if ai.shape() != (n, n) {
                return Err(TsError::Dimension(format!(
                    "A_{} is {}×{}, expected {n}×{n}",
                    i + 1,
                    ai.nrows(),
                    ai.ncols()
                )));
            }
            if bi.shape() != (n, m) {
                return Err(TsError::Dimension(format!(
                    "B_{} is {}×{}, expected {n}×{m}",
                    i + 1,
                    bi.nrows(),
                    bi.ncols()
                )));
            }
            if !finite(ai) || !finite(bi) {
                return Err(TsError::NonFinite(format!("vertex {}", i + 1)));
            }
        }
        if c.ncols() != n {
            return Err(TsError::Dimension(format!(
                "C is {}×{}, expected p×{n}",
                c.nrows(),
                c.ncols()
            )));
        }
        if bd.nrows() != n {
            return Err(TsError::Dimension(format!(
                "B_d is {}×{}, expected {n}×n_d",
                bd.nrows(),
                bd.ncols()
            )));
        }
        if df.nrows() != c.nrows() || df.ncols() == 0 || df.ncols() > c.nrows() {
            return Err(TsError::Dimension(format!(
                "D_f is {}×{}, expected {}×s with 1 ≤ s ≤ {}",
                df.nrows(),
                df.ncols(),
                c.nrows(),
                c.nrows()
            )));
        }
        for (name, mat) in [("C", &c), ("B_d", &bd), ("D_f", &df)] {
            if !finite(mat) {
                return Err(TsError::NonFinite(name.into()));
            }
        }
        if crate::linalg::rank(&df, 1e-12) < df.ncols() {
            return Err(TsError::Dimension(format!(
                "D_f ({}×{}) must have full column rank",
                df.nrows(),
                df.ncols()
            )));
        }
        Ok(Self {
            a,
            b,
            c,
            bd,
            df,
            rules,
        })
    }

    /// States n.
    pub fn n(&self) -> usize {
        self.a[0].nrows()
    }
    /// Inputs m.
    pub fn m(&self) -> usize {
        self.b[0].ncols()
    }
    /// Outputs p.
    pub fn p(&self) -> usize {
        self.c.nrows()
    }
    /// Fault channels s.
    pub fn s(&self) -> usize {
        self.df.ncols()
    }
    /// Disturbance channels n_d.
    pub fn nd(&self) -> usize {
        self.bd.ncols()
    }
    /// Rules r.
    pub fn r(&self) -> usize {
        self.a.len()
    }

    /// Convex sums `(Σ μ_i A_i, Σ μ_i B_i)`.
    pub fn blend(&self, mu: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut a = DMatrix::zeros(self.n(), self.n());
        let mut b = DMatrix::zeros(self.n(), self.m());
        for (i, &w) in mu.iter().enumerate() {
            a += &self.a[i] * w;
            b += &self.b[i] * w;
        }
        (a, b)
    }

    /// `ẋ = Σ μ_i (A_i x + B_i u) + B_d d` (METHOD.md §1).
    pub fn derivative(
        &self,
        mu: &[f64],
        x: &DVector<f64>,
        u: &DVector<f64>,
        d: &DVector<f64>,
    ) -> DVector<f64> {
        let (a, b) = self.blend(mu);
        a * x + b * u + &self.bd * d
    }
}
