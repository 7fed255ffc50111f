//! Affine matrix expressions: every entry is `constant + Σ coeff·x_k` over the problem's scalar
//! decision variables.

use crate::LmiError;
use nalgebra::DMatrix;

/// One affine scalar form `constant + Σ coeff·x[index]`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LinForm {
    /// The constant part.
    pub constant: f64,
    /// `(scalar variable index, coefficient)`; kept sorted by index with no duplicates or zeros
    /// after [`LinForm::normalize`].
    pub terms: Vec<(usize, f64)>,
}

impl LinForm {
    /// Sorts terms, merges duplicates and drops exact zeros.
    pub fn normalize(&mut self) {
        if self.terms.len() > 1 {
            self.terms.sort_unstable_by_key(|t| t.0);
            let mut out: Vec<(usize, f64)> = Vec::with_capacity(self.terms.len());
            for &(k, c) in &self.terms {
                match out.last_mut() {
                    Some(last) if last.0 == k => last.1 += c,
                    _ => out.push((k, c)),
                }
            }
            self.terms = out;
        }
        self.terms.retain(|t| t.1 != 0.0);
    }

    /// `self += scale · other`.
    fn add_scaled(&mut self, other: &LinForm, scale: f64) {
        if scale == 0.0 {
            return;
        }
        self.constant += scale * other.constant;
        self.terms
            .extend(other.terms.iter().map(|&(k, c)| (k, scale * c)));
    }

    /// Value at the point `x`.
    pub fn eval(&self, x: &[f64]) -> f64 {
        self.constant + self.terms.iter().map(|&(k, c)| c * x[k]).sum::<f64>()
    }

    /// Largest absolute difference between two normalised forms (constant and coefficients).
    pub(crate) fn max_abs_diff(&self, other: &LinForm) -> f64 {
        let mut worst = (self.constant - other.constant).abs();
        let (mut i, mut j) = (0, 0);
        while i < self.terms.len() || j < other.terms.len() {
            let a = self.terms.get(i).copied();
            let b = other.terms.get(j).copied();
            let d = match (a, b) {
                (Some(a), Some(b)) if a.0 == b.0 => {
                    i += 1;
                    j += 1;
                    a.1 - b.1
                }
                (Some(a), Some(b)) if a.0 < b.0 => {
                    i += 1;
                    a.1
                }
                (Some(_), Some(b)) => {
                    j += 1;
                    b.1
                }
                (Some(a), None) => {
                    i += 1;
                    a.1
                }
                (None, Some(b)) => {
                    j += 1;
                    b.1
                }
                (None, None) => 0.0,
            };
            worst = worst.max(d.abs());
        }
        worst
    }

    /// Largest magnitude of the constant or a coefficient (for relative tolerances).
    pub(crate) fn scale(&self) -> f64 {
        self.terms
            .iter()
            .fold(self.constant.abs(), |m, t| m.max(t.1.abs()))
    }
}

/// An affine matrix expression of the problem's variables, `rows × cols`, stored row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    rows: usize,
    cols: usize,
    entries: Vec<LinForm>,
}

fn shape_err(op: &str, a: (usize, usize), b: (usize, usize)) -> LmiError {
    LmiError::Shape {
        op: op.to_string(),
        left_rows: a.0,
        left_cols: a.1,
        right_rows: b.0,
        right_cols: b.1,
    }
}

impl Expr {
    pub(crate) fn from_entries(rows: usize, cols: usize, entries: Vec<LinForm>) -> Self {
        debug_assert_eq!(entries.len(), rows * cols);
        Self {
            rows,
            cols,
            entries,
        }
    }

    /// The constant matrix `m`. Non-finite entries are rejected when the expression is
    /// constrained (so the error can name the constraint).
    pub fn constant(m: &DMatrix<f64>) -> Self {
        let (rows, cols) = m.shape();
        let entries = (0..rows * cols)
            .map(|idx| LinForm {
                constant: m[(idx / cols, idx % cols)],
                terms: Vec::new(),
            })
            .collect();
        Self {
            rows,
            cols,
            entries,
        }
    }

    /// The `rows × cols` zero matrix.
    pub fn zeros(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            entries: vec![LinForm::default(); rows * cols],
        }
    }

    /// The `n × n` identity.
    pub fn identity(n: usize) -> Self {
        Self::constant(&DMatrix::identity(n, n))
    }

    /// A constant scalar.
    pub fn scalar(v: f64) -> Self {
        Self::constant(&DMatrix::from_element(1, 1, v))
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// `(rows, cols)`.
    pub fn shape(&self) -> (usize, usize) {
        (self.rows, self.cols)
    }

    /// Entry `(i, j)`.
    pub fn entry(&self, i: usize, j: usize) -> &LinForm {
        &self.entries[i * self.cols + j]
    }

    pub(crate) fn entries(&self) -> &[LinForm] {
        &self.entries
    }

    /// Every constant part is finite.
    pub fn is_finite(&self) -> bool {
        self.entries
            .iter()
            .all(|e| e.constant.is_finite() && e.terms.iter().all(|t| t.1.is_finite()))
    }

    /// `self + other`.
    pub fn add(&self, other: &Expr) -> Result<Expr, LmiError> {
        self.combine(other, 1.0, "add")
    }

    /// `self − other`.
    pub fn sub(&self, other: &Expr) -> Result<Expr, LmiError> {
        self.combine(other, -1.0, "sub")
    }

    fn combine(&self, other: &Expr, sign: f64, op: &str) -> Result<Expr, LmiError> {
        if self.shape() != other.shape() {
            return Err(shape_err(op, self.shape(), other.shape()));
        }
        let entries = self
            .entries
            .iter()
            .zip(&other.entries)
            .map(|(a, b)| {
                let mut e = a.clone();
                e.add_scaled(b, sign);
                e.normalize();
                e
            })
            .collect();
        Ok(Expr::from_entries(self.rows, self.cols, entries))
    }

    /// `s · self`.
    pub fn scale(&self, s: f64) -> Expr {
        let entries = self
            .entries
            .iter()
            .map(|e| {
                let mut out = LinForm::default();
                out.add_scaled(e, s);
                out.normalize();
                out
            })
            .collect();
        Expr::from_entries(self.rows, self.cols, entries)
    }

    /// `−self`.
    pub fn neg(&self) -> Expr {
        self.scale(-1.0)
    }

    /// `selfᵀ`.
    pub fn t(&self) -> Expr {
        let entries = (0..self.rows * self.cols)
            .map(|idx| {
                let (i, j) = (idx / self.rows, idx % self.rows);
                self.entry(j, i).clone()
            })
            .collect();
        Expr::from_entries(self.cols, self.rows, entries)
    }

    /// `He(self) = self + selfᵀ`.
    pub fn he(&self) -> Result<Expr, LmiError> {
        self.add(&self.t())
            .map_err(|_| shape_err("he (needs square)", self.shape(), self.shape()))
    }

    /// `m · self` (constant on the left).
    pub fn lmul(&self, m: &DMatrix<f64>) -> Result<Expr, LmiError> {
        if m.ncols() != self.rows {
            return Err(shape_err("lmul (M·X)", m.shape(), self.shape()));
        }
        let (r, c) = (m.nrows(), self.cols);
        let mut entries = Vec::with_capacity(r * c);
        for i in 0..r {
            for j in 0..c {
                let mut e = LinForm::default();
                for k in 0..self.rows {
                    e.add_scaled(self.entry(k, j), m[(i, k)]);
                }
                e.normalize();
                entries.push(e);
            }
        }
        Ok(Expr::from_entries(r, c, entries))
    }

    /// `self · m` (constant on the right).
    pub fn rmul(&self, m: &DMatrix<f64>) -> Result<Expr, LmiError> {
        if self.cols != m.nrows() {
            return Err(shape_err("rmul (X·M)", self.shape(), m.shape()));
        }
        let (r, c) = (self.rows, m.ncols());
        let mut entries = Vec::with_capacity(r * c);
        for i in 0..r {
            for j in 0..c {
                let mut e = LinForm::default();
                for k in 0..self.cols {
                    e.add_scaled(self.entry(i, k), m[(k, j)]);
                }
                e.normalize();
                entries.push(e);
            }
        }
        Ok(Expr::from_entries(r, c, entries))
    }

    /// `m ⊗ self` (Kronecker product with a constant on the left). With a 1×1 `self` this is
    /// `self · m`, the way to write `λ² I` for a scalar variable.
    pub fn kron_left(&self, m: &DMatrix<f64>) -> Expr {
        let (r, c) = (m.nrows() * self.rows, m.ncols() * self.cols);
        let mut entries = Vec::with_capacity(r * c);
        for i in 0..r {
            for j in 0..c {
                let (bi, bj) = (i / self.rows, j / self.cols);
                let mut e = LinForm::default();
                e.add_scaled(self.entry(i % self.rows, j % self.cols), m[(bi, bj)]);
                e.normalize();
                entries.push(e);
            }
        }
        Expr::from_entries(r, c, entries)
    }

    /// `self ⊗ m` (Kronecker product with a constant on the right).
    pub fn kron_right(&self, m: &DMatrix<f64>) -> Expr {
        let (mr, mc) = m.shape();
        let (r, c) = (self.rows * mr, self.cols * mc);
        let mut entries = Vec::with_capacity(r * c);
        for i in 0..r {
            for j in 0..c {
                let mut e = LinForm::default();
                e.add_scaled(self.entry(i / mr, j / mc), m[(i % mr, j % mc)]);
                e.normalize();
                entries.push(e);
            }
        }
        Expr::from_entries(r, c, entries)
    }

    /// A block matrix. `None` blocks are zero; each block row must agree in height and each
    /// block column in width, and every row and column needs at least one `Some` block to fix
    /// its size (use [`Expr::zeros`] otherwise).
    pub fn block(blocks: &[Vec<Option<&Expr>>]) -> Result<Expr, LmiError> {
        let nbr = blocks.len();
        let nbc = blocks.first().map_or(0, |r| r.len());
        let mut heights = vec![None; nbr];
        let mut widths = vec![None; nbc];
        for (bi, row) in blocks.iter().enumerate() {
            if row.len() != nbc {
                return Err(shape_err(
                    &format!("block row {bi} length"),
                    (row.len(), 0),
                    (nbc, 0),
                ));
            }
            for (bj, b) in row.iter().enumerate() {
                if let Some(b) = b {
                    for (slot, v, what) in [
                        (&mut heights[bi], b.rows, "height"),
                        (&mut widths[bj], b.cols, "width"),
                    ] {
                        match slot {
                            Some(h) if *h != v => {
                                return Err(shape_err(
                                    &format!("block ({bi},{bj}) {what}"),
                                    (*h, 0),
                                    (v, 0),
                                ))
                            }
                            _ => *slot = Some(v),
                        }
                    }
                }
            }
        }
        let heights: Vec<usize> = heights
            .into_iter()
            .enumerate()
            .map(|(i, h)| {
                h.ok_or_else(|| shape_err(&format!("block row {i} is all zero"), (0, 0), (0, 0)))
            })
            .collect::<Result<_, _>>()?;
        let widths: Vec<usize> = widths
            .into_iter()
            .enumerate()
            .map(|(j, w)| {
                w.ok_or_else(|| shape_err(&format!("block column {j} is all zero"), (0, 0), (0, 0)))
            })
            .collect::<Result<_, _>>()?;
        let (rows, cols) = (heights.iter().sum::<usize>(), widths.iter().sum::<usize>());
        let mut out = Expr::zeros(rows, cols);
        let mut r0 = 0;
        for (bi, row) in blocks.iter().enumerate() {
            let mut c0 = 0;
            for (bj, b) in row.iter().enumerate() {
                if let Some(b) = b {
                    for i in 0..b.rows {
                        for j in 0..b.cols {
                            out.entries[(r0 + i) * cols + c0 + j] = b.entry(i, j).clone();
                        }
                    }
                }
                c0 += widths[bj];
            }
            r0 += heights[bi];
        }
        Ok(out)
    }

    /// A symmetric block matrix from its lower triangle: `lower[i][j]` for `j ≤ i`, with the
    /// upper blocks filled in as transposes (the `*` of LMI notation).
    pub fn sym_block(lower: &[Vec<Option<&Expr>>]) -> Result<Expr, LmiError> {
        let n = lower.len();
        let transposes: Vec<Vec<Option<Expr>>> = (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        if j > i {
                            lower[j].get(i).copied().flatten().map(Expr::t)
                        } else {
                            None
                        }
                    })
                    .collect()
            })
            .collect();
        let mut grid: Vec<Vec<Option<&Expr>>> = Vec::with_capacity(n);
        for i in 0..n {
            if lower[i].len() != i + 1 {
                return Err(shape_err(
                    &format!("sym_block row {i} needs {} blocks", i + 1),
                    (lower[i].len(), 0),
                    (i + 1, 0),
                ));
            }
            let row = (0..n)
                .map(|j| {
                    if j <= i {
                        lower[i][j]
                    } else {
                        transposes[i][j].as_ref()
                    }
                })
                .collect();
            grid.push(row);
        }
        Expr::block(&grid)
    }

    /// Block-diagonal matrix of the given blocks.
    pub fn diag(blocks: &[&Expr]) -> Expr {
        let rows = blocks.iter().map(|b| b.rows).sum();
        let cols = blocks.iter().map(|b| b.cols).sum();
        let mut out = Expr::zeros(rows, cols);
        let (mut r0, mut c0) = (0, 0);
        for b in blocks {
            for i in 0..b.rows {
                for j in 0..b.cols {
                    out.entries[(r0 + i) * cols + c0 + j] = b.entry(i, j).clone();
                }
            }
            r0 += b.rows;
            c0 += b.cols;
        }
        out
    }

    /// Rows `r0..r0+nr`, columns `c0..c0+nc`.
    pub fn sub_block(&self, r0: usize, c0: usize, nr: usize, nc: usize) -> Result<Expr, LmiError> {
        if r0 + nr > self.rows || c0 + nc > self.cols {
            return Err(shape_err("sub_block", self.shape(), (r0 + nr, c0 + nc)));
        }
        let entries = (0..nr * nc)
            .map(|idx| self.entry(r0 + idx / nc, c0 + idx % nc).clone())
            .collect();
        Ok(Expr::from_entries(nr, nc, entries))
    }

    /// Value at the point `x` (the full decision vector).
    pub fn eval(&self, x: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(self.rows, self.cols, |i, j| self.entry(i, j).eval(x))
    }

    /// Largest scalar-variable index used, if any.
    pub(crate) fn max_var_index(&self) -> Option<usize> {
        self.entries
            .iter()
            .flat_map(|e| e.terms.iter().map(|t| t.0))
            .max()
    }
}
