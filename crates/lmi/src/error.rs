use thiserror::Error;

/// Everything that can go wrong while modelling or solving an LMI problem. Each variant names
/// the operation or constraint it comes from.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LmiError {
    /// Two operands of an operation have incompatible shapes.
    #[error("{op}: shape mismatch, {left_rows}×{left_cols} vs {right_rows}×{right_cols}")]
    Shape {
        /// The operation (e.g. "add", "lmul", "block row 2").
        op: String,
        left_rows: usize,
        left_cols: usize,
        right_rows: usize,
        right_cols: usize,
    },
    /// A matrix inequality was given a non-square expression.
    #[error("constraint '{constraint}': a matrix inequality needs a square expression, got {rows}×{cols}")]
    NotSquare {
        constraint: String,
        rows: usize,
        cols: usize,
    },
    /// A matrix inequality was given an expression that is not symmetric in every realisation.
    #[error("constraint '{constraint}': expression is not symmetric (entry ({row},{col}) differs from ({col},{row}) by {mismatch:.3e})")]
    Asymmetric {
        constraint: String,
        row: usize,
        col: usize,
        mismatch: f64,
    },
    /// A scalar was expected (objective, scalar constraint).
    #[error("{context}: expected a 1×1 expression, got {rows}×{cols}")]
    NotScalar {
        context: String,
        rows: usize,
        cols: usize,
    },
    /// A constant matrix holds NaN or ±∞.
    #[error("{context}: non-finite number in a constant matrix")]
    NonFinite { context: String },
    /// A variable of another problem (or an out-of-range index) was used.
    #[error("{context}: variable does not belong to this problem")]
    ForeignVariable { context: String },
    /// A margin or setting is out of range.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// Clarabel refused the problem data.
    #[error("solver set-up failed: {0}")]
    Solver(String),
}
