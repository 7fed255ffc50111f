//! Takagi–Sugeno fuzzy models (METHOD.md §1): membership functions, normalised rule weights,
//! vertex systems `(A_i, B_i; C, B_d, D_f)`, and fitting of memberships with linear
//! consequents by Levenberg–Marquardt plus least squares.

pub mod linalg;
