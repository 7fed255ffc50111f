//! Serde helpers: matrices as nested row-major arrays (`[[a, b], [c, d]]`), the form people and
//! scripts read, instead of nalgebra's column-major storage dump.

use nalgebra::DMatrix;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Rows of a matrix.
pub fn to_rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    (0..m.nrows())
        .map(|i| m.row(i).iter().copied().collect())
        .collect()
}

/// A matrix from rows; `Err` names the problem (ragged, empty).
pub fn from_rows(rows: &[Vec<f64>]) -> Result<DMatrix<f64>, String> {
    let r = rows.len();
    let c = rows.first().map_or(0, Vec::len);
    if let Some((i, row)) = rows.iter().enumerate().find(|(_, row)| row.len() != c) {
        return Err(format!(
            "ragged matrix: row {i} has {} entries, row 0 has {c}",
            row.len()
        ));
    }
    Ok(DMatrix::from_fn(r, c, |i, j| rows[i][j]))
}

/// `#[serde(with = "tsmodel::rows")]` for `DMatrix<f64>`.
pub fn serialize<S: Serializer>(m: &DMatrix<f64>, s: S) -> Result<S::Ok, S::Error> {
    to_rows(m).serialize(s)
}

/// See [`serialize`].
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<DMatrix<f64>, D::Error> {
    let rows = Vec::<Vec<f64>>::deserialize(d)?;
    from_rows(&rows).map_err(D::Error::custom)
}

/// `#[serde(with = "tsmodel::rows::list")]` for `Vec<DMatrix<f64>>`.
pub mod list {
    use super::*;

    /// Serialises each matrix as rows.
    pub fn serialize<S: Serializer>(v: &[DMatrix<f64>], s: S) -> Result<S::Ok, S::Error> {
        v.iter().map(to_rows).collect::<Vec<_>>().serialize(s)
    }

    /// See [`serialize`].
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<DMatrix<f64>>, D::Error> {
        let all = Vec::<Vec<Vec<f64>>>::deserialize(d)?;
        all.iter()
            .map(|m| from_rows(m).map_err(D::Error::custom))
            .collect()
    }
}
