//! Problem → Clarabel standard form `min qᵀx  s.t.  A x + s = b, s ∈ K`.
//!
//! This module alone knows Clarabel's PSD-triangle convention: a symmetric `n × n` slack `S`
//! is the vector of its UPPER triangle taken column by column, with off-diagonal entries
//! scaled by √2 (so that `⟨svec X, svec Y⟩ = tr(XY)`).

use crate::expr::{Expr, LinForm};
use crate::problem::{ConstraintKind, Objective, Problem};
use crate::LmiError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::SupportedConeT;

/// Length of the svec of an `n × n` symmetric matrix.
pub fn svec_len(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Position of entry `(i, j)` (either triangle) of an `n × n` symmetric matrix in Clarabel's
/// svec: upper triangle, column by column.
pub fn svec_index(i: usize, j: usize) -> usize {
    let (r, c) = (i.min(j), i.max(j));
    c * (c + 1) / 2 + r
}

/// One cone block of the compiled problem, tied back to its constraint.
#[derive(Clone, Debug)]
pub struct Block {
    /// Index of the constraint in `Problem::constraints()`.
    pub constraint: usize,
    /// First row of `A` that belongs to it.
    pub first_row: usize,
    /// Number of rows.
    pub rows: usize,
    /// Positive scale applied to the whole block (equilibration; does not change feasibility).
    pub scale: f64,
}

/// Clarabel's data for a problem.
#[derive(Clone, Debug)]
pub struct CompiledProblem {
    /// Linear objective (minimisation; a maximisation is negated).
    pub q: Vec<f64>,
    /// Constant of the objective (not seen by Clarabel).
    pub objective_constant: f64,
    /// `true` if the user maximises (so the reported objective is `−qᵀx`).
    pub maximize: bool,
    /// Constraint matrix (CSC).
    pub a: CscMatrix<f64>,
    /// Right-hand side.
    pub b: Vec<f64>,
    /// Cones, in row order.
    pub cones: Vec<SupportedConeT<f64>>,
    /// Row blocks, one per constraint.
    pub blocks: Vec<Block>,
}

struct Triplets {
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
    b: Vec<f64>,
}

impl Triplets {
    /// Appends the row `s = b − A x` for the slack value `s = scale · form(x)`.
    fn push_slack(&mut self, form: &LinForm, scale: f64) {
        let row = self.b.len();
        self.b.push(scale * form.constant);
        for &(k, c) in &form.terms {
            self.rows.push(row);
            self.cols.push(k);
            self.vals.push(-scale * c);
        }
    }
}

/// The three cone groups, in the row order of the compiled problem.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Group {
    Equality,
    Scalar,
    Matrix,
}

impl Group {
    fn of(kind: ConstraintKind) -> Self {
        match kind {
            ConstraintKind::Equal => Group::Equality,
            ConstraintKind::ScalarAtMost { .. } | ConstraintKind::ScalarAtLeast { .. } => {
                Group::Scalar
            }
            ConstraintKind::NegativeDefinite { .. }
            | ConstraintKind::PositiveDefinite { .. }
            | ConstraintKind::NegativeSemidefinite => Group::Matrix,
        }
    }
}

/// The matrix that must be PSD for a matrix-inequality constraint.
fn psd_side(kind: ConstraintKind, expr: &Expr) -> Result<Expr, LmiError> {
    let n = expr.rows();
    let id = Expr::identity(n);
    match kind {
        ConstraintKind::NegativeDefinite { margin } => expr.neg().sub(&id.scale(margin)),
        ConstraintKind::PositiveDefinite { margin } => expr.sub(&id.scale(margin)),
        ConstraintKind::NegativeSemidefinite => Ok(expr.neg()),
        _ => unreachable!("psd_side is only called for matrix inequalities"),
    }
}

fn block_scale(forms: &[&LinForm]) -> f64 {
    let m = forms
        .iter()
        .flat_map(|f| f.terms.iter().map(|t| t.1.abs()))
        .fold(0.0, f64::max);
    if m > 0.0 && m.is_finite() {
        1.0 / m
    } else {
        1.0
    }
}

/// Builds Clarabel's `(q, A, b, K)`. Equalities come first (one zero cone), then scalar
/// inequalities (one nonnegative cone), then one PSD-triangle cone per matrix inequality.
pub(crate) fn compile(problem: &Problem) -> Result<CompiledProblem, LmiError> {
    let n = problem.n_scalars();
    let mut t = Triplets {
        rows: Vec::new(),
        cols: Vec::new(),
        vals: Vec::new(),
        b: Vec::new(),
    };
    let mut blocks = Vec::new();
    let mut cones = Vec::new();

    for group in [Group::Equality, Group::Scalar, Group::Matrix] {
        let first_of_group = t.b.len();
        for (ci, c) in problem
            .constraints()
            .iter()
            .enumerate()
            .filter(|(_, c)| Group::of(c.kind) == group)
        {
            let first_row = t.b.len();
            match group {
                Group::Equality => {
                    // A x = −constant, i.e. slack s = form(x) must be 0: s = b − A x with
                    // b = constant, A = −coeffs gives s = form(x).
                    let forms: Vec<&LinForm> = c.expr.entries().iter().collect();
                    let scale = block_scale(&forms);
                    for f in forms {
                        t.push_slack(f, scale);
                    }
                    blocks.push(Block {
                        constraint: ci,
                        first_row,
                        rows: t.b.len() - first_row,
                        scale,
                    });
                }
                Group::Scalar => {
                    let f = c.expr.entry(0, 0);
                    let mut slack = LinForm::default();
                    match c.kind {
                        ConstraintKind::ScalarAtMost { bound } => {
                            slack.constant = bound - f.constant;
                            slack.terms = f.terms.iter().map(|&(k, v)| (k, -v)).collect();
                        }
                        ConstraintKind::ScalarAtLeast { bound } => {
                            slack.constant = f.constant - bound;
                            slack.terms = f.terms.clone();
                        }
                        _ => unreachable!(),
                    }
                    let scale = block_scale(&[&slack]);
                    t.push_slack(&slack, scale);
                    blocks.push(Block {
                        constraint: ci,
                        first_row,
                        rows: 1,
                        scale,
                    });
                }
                Group::Matrix => {
                    let s = psd_side(c.kind, &c.expr)?;
                    let dim = s.rows();
                    // Upper triangle column by column; off-diagonals are the average of the two
                    // (equal after the symmetry check) scaled by √2.
                    let mut forms = Vec::with_capacity(svec_len(dim));
                    for col in 0..dim {
                        for row in 0..=col {
                            let mut f = s.entry(row, col).clone();
                            if row != col {
                                let mut g = LinForm {
                                    constant: (f.constant + s.entry(col, row).constant)
                                        * std::f64::consts::FRAC_1_SQRT_2,
                                    terms: Vec::new(),
                                };
                                g.terms = f
                                    .terms
                                    .iter()
                                    .chain(s.entry(col, row).terms.iter())
                                    .map(|&(k, v)| (k, v * std::f64::consts::FRAC_1_SQRT_2))
                                    .collect();
                                g.normalize();
                                f = g;
                            }
                            debug_assert_eq!(forms.len(), svec_index(row, col));
                            forms.push(f);
                        }
                    }
                    let refs: Vec<&LinForm> = forms.iter().collect();
                    let scale = block_scale(&refs);
                    for f in &forms {
                        t.push_slack(f, scale);
                    }
                    blocks.push(Block {
                        constraint: ci,
                        first_row,
                        rows: t.b.len() - first_row,
                        scale,
                    });
                    cones.push(SupportedConeT::PSDTriangleConeT(dim));
                }
            }
        }
        let rows_in_group = t.b.len() - first_of_group;
        if rows_in_group > 0 {
            match group {
                Group::Equality => cones.push(SupportedConeT::ZeroConeT(rows_in_group)),
                Group::Scalar => cones.push(SupportedConeT::NonnegativeConeT(rows_in_group)),
                Group::Matrix => {}
            }
        }
    }

    let (q, objective_constant, maximize) = match problem.objective() {
        Objective::Feasibility => (vec![0.0; n], 0.0, false),
        Objective::Minimize(e) | Objective::Maximize(e) => {
            let maximize = matches!(problem.objective(), Objective::Maximize(_));
            let sign = if maximize { -1.0 } else { 1.0 };
            let f = e.entry(0, 0);
            let mut q = vec![0.0; n];
            for &(k, c) in &f.terms {
                q[k] += sign * c;
            }
            (q, f.constant, maximize)
        }
    };

    let m = t.b.len();
    let a = csc_from_triplets(m, n, &t.rows, &t.cols, &t.vals);
    Ok(CompiledProblem {
        q,
        objective_constant,
        maximize,
        a,
        b: t.b,
        cones,
        blocks,
    })
}

/// CSC from (row, col, value) triplets; duplicates are summed.
fn csc_from_triplets(
    m: usize,
    n: usize,
    rows: &[usize],
    cols: &[usize],
    vals: &[f64],
) -> CscMatrix<f64> {
    let mut order: Vec<usize> = (0..vals.len()).collect();
    order.sort_unstable_by_key(|&k| (cols[k], rows[k]));
    let mut colptr = vec![0usize; n + 1];
    let mut rowval = Vec::with_capacity(vals.len());
    let mut nzval: Vec<f64> = Vec::with_capacity(vals.len());
    let mut last: Option<(usize, usize)> = None;
    for k in order {
        let key = (cols[k], rows[k]);
        if last == Some(key) {
            *nzval.last_mut().expect("a previous entry exists") += vals[k];
            continue;
        }
        rowval.push(rows[k]);
        nzval.push(vals[k]);
        colptr[cols[k] + 1] += 1;
        last = Some(key);
    }
    for j in 0..n {
        colptr[j + 1] += colptr[j];
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}
