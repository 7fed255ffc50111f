//! MODEL.json: vertex matrices for scripting on raw matrices (`tsftc analyze`, `tsftc synth`).
//!
//! ```json
//! {"A": [A_1, …, A_r], "B": [B_1, …] (optional), "C": C (optional), "Bd": B_d (optional),
//!  "Cz": C_z (optional, default I), "Df": D_f (optional)}
//! ```
//! Matrices are nested row-major arrays. The file is walked by hand (not by a derived
//! deserialiser) so every error names the field and the index where it occurs.

use crate::Error;
use nalgebra::DMatrix;
use serde_json::Value;
use std::path::Path;

/// A validated vertex model.
#[derive(Clone, Debug)]
pub struct ModelFile {
    /// `A_i`, all `n × n`.
    pub a: Vec<DMatrix<f64>>,
    /// `B_i`, all `n × m` (one per vertex).
    pub b: Option<Vec<DMatrix<f64>>>,
    /// `C`, `p × n`.
    pub c: Option<DMatrix<f64>>,
    /// `B_d`, `n × n_d`.
    pub bd: Option<DMatrix<f64>>,
    /// `C_z`, `n_z × n` (absent: identity).
    pub cz: Option<DMatrix<f64>>,
    /// `D_f`, `p × s`.
    pub df: Option<DMatrix<f64>>,
}

const KEYS: [&str; 6] = ["A", "B", "C", "Bd", "Cz", "Df"];

fn bad(file: &str, field: &str, what: impl std::fmt::Display) -> Error {
    Error::Input(format!("{file}: {field}: {what}"))
}

fn matrix(file: &str, field: &str, v: &Value) -> Result<DMatrix<f64>, Error> {
    let rows = v
        .as_array()
        .ok_or_else(|| bad(file, field, "expected a matrix (array of rows)"))?;
    if rows.is_empty() {
        return Err(bad(file, field, "empty matrix"));
    }
    let mut data: Vec<Vec<f64>> = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        let row = row.as_array().ok_or_else(|| {
            bad(
                file,
                &format!("{field}[{i}]"),
                "expected a row (array of numbers)",
            )
        })?;
        if row.is_empty() {
            return Err(bad(file, &format!("{field}[{i}]"), "empty row"));
        }
        let mut out = Vec::with_capacity(row.len());
        for (j, x) in row.iter().enumerate() {
            let x = x.as_f64().ok_or_else(|| {
                bad(
                    file,
                    &format!("{field}[{i}][{j}]"),
                    format!("expected a number, got {x}"),
                )
            })?;
            if !x.is_finite() {
                return Err(bad(
                    file,
                    &format!("{field}[{i}][{j}]"),
                    "non-finite number",
                ));
            }
            out.push(x);
        }
        if let Some(first) = data.first() {
            if first.len() != out.len() {
                return Err(bad(
                    file,
                    &format!("{field}[{i}]"),
                    format!(
                        "ragged rows: {} entries, row 0 has {}",
                        out.len(),
                        first.len()
                    ),
                ));
            }
        }
        data.push(out);
    }
    let (r, c) = (data.len(), data[0].len());
    Ok(DMatrix::from_fn(r, c, |i, j| data[i][j]))
}

fn matrix_list(file: &str, field: &str, v: &Value) -> Result<Vec<DMatrix<f64>>, Error> {
    let items = v
        .as_array()
        .ok_or_else(|| bad(file, field, "expected a list of matrices"))?;
    if items.is_empty() {
        return Err(bad(file, field, "empty list"));
    }
    items
        .iter()
        .enumerate()
        .map(|(k, m)| matrix(file, &format!("{field}[{k}]"), m))
        .collect()
}

fn shape_error(file: &str, field: &str, m: &DMatrix<f64>, expected: String) -> Error {
    bad(
        file,
        field,
        format!("is {}×{}, expected {expected}", m.nrows(), m.ncols()),
    )
}

impl ModelFile {
    /// Reads and validates a model file.
    ///
    /// # Errors
    /// [`Error::Read`] when it cannot be read; [`Error::Input`] naming the file and the field.
    pub fn read(path: &Path) -> Result<Self, Error> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&path.display().to_string(), &text)
    }

    /// Parses and validates model text; `file` names it in errors.
    ///
    /// # Errors
    /// [`Error::Input`] naming the file and the field.
    pub fn parse(file: &str, text: &str) -> Result<Self, Error> {
        let root: Value = serde_json::from_str(text)
            .map_err(|e| Error::Input(format!("{file}: invalid JSON: {e}")))?;
        let obj = root.as_object().ok_or_else(|| {
            Error::Input(format!("{file}: expected a JSON object at the top level"))
        })?;
        if let Some(k) = obj.keys().find(|k| !KEYS.contains(&k.as_str())) {
            return Err(Error::Input(format!(
                "{file}: unknown key '{k}' (known: {})",
                KEYS.join(", ")
            )));
        }
        let a = matrix_list(
            file,
            "A",
            obj.get("A")
                .ok_or_else(|| Error::Input(format!("{file}: missing key 'A'")))?,
        )?;
        let b = obj
            .get("B")
            .map(|v| matrix_list(file, "B", v))
            .transpose()?;
        let c = obj.get("C").map(|v| matrix(file, "C", v)).transpose()?;
        let bd = obj.get("Bd").map(|v| matrix(file, "Bd", v)).transpose()?;
        let cz = obj.get("Cz").map(|v| matrix(file, "Cz", v)).transpose()?;
        let df = obj.get("Df").map(|v| matrix(file, "Df", v)).transpose()?;
        Self::new(file, a, b, c, bd, cz, df)
    }

    /// A model from matrices (from Rust or Python rather than a file), with the checks a model
    /// file gets: at least one vertex, every matrix finite and of the right shape; `origin`
    /// names the model in errors.
    ///
    /// # Errors
    /// [`Error::Input`] naming the origin, the field and what was expected.
    pub fn new(
        file: &str,
        a: Vec<DMatrix<f64>>,
        b: Option<Vec<DMatrix<f64>>>,
        c: Option<DMatrix<f64>>,
        bd: Option<DMatrix<f64>>,
        cz: Option<DMatrix<f64>>,
        df: Option<DMatrix<f64>>,
    ) -> Result<Self, Error> {
        if a.is_empty() || a[0].nrows() == 0 {
            return Err(bad(file, "A", "needs at least one non-empty vertex matrix"));
        }
        let all = a
            .iter()
            .map(|m| ("A", m))
            .chain(b.iter().flatten().map(|m| ("B", m)))
            .chain(c.iter().map(|m| ("C", m)))
            .chain(bd.iter().map(|m| ("Bd", m)))
            .chain(cz.iter().map(|m| ("Cz", m)))
            .chain(df.iter().map(|m| ("Df", m)));
        for (field, m) in all {
            if m.iter().any(|v| !v.is_finite()) {
                return Err(bad(file, field, "holds a NaN or an infinite number"));
            }
        }
        let n = a[0].nrows();
        for (i, ai) in a.iter().enumerate() {
            if ai.shape() != (n, n) {
                return Err(shape_error(
                    file,
                    &format!("A[{i}]"),
                    ai,
                    format!("{n}×{n} (square, as A[0])"),
                ));
            }
        }
        if let Some(b) = &b {
            if b.len() != a.len() {
                return Err(bad(
                    file,
                    "B",
                    format!("has {} matrices, A has {}", b.len(), a.len()),
                ));
            }
            let m = b[0].ncols();
            for (i, bi) in b.iter().enumerate() {
                if bi.shape() != (n, m) {
                    return Err(shape_error(
                        file,
                        &format!("B[{i}]"),
                        bi,
                        format!("{n}×{m}"),
                    ));
                }
            }
        }
        if let Some(c) = &c {
            if c.ncols() != n {
                return Err(shape_error(file, "C", c, format!("p×{n}")));
            }
        }
        if let Some(bd) = &bd {
            if bd.nrows() != n {
                return Err(shape_error(file, "Bd", bd, format!("{n}×n_d")));
            }
        }
        if let Some(cz) = &cz {
            if cz.ncols() != n {
                return Err(shape_error(file, "Cz", cz, format!("n_z×{n}")));
            }
        }
        if let Some(df) = &df {
            let Some(c) = &c else {
                return Err(bad(file, "Df", "needs C (D_f acts on the outputs)"));
            };
            if df.nrows() != c.nrows() {
                return Err(shape_error(
                    file,
                    "Df",
                    df,
                    format!("{}×s (rows of C)", c.nrows()),
                ));
            }
        }
        Ok(Self {
            a,
            b,
            c,
            bd,
            cz,
            df,
        })
    }

    /// Number of states.
    pub fn n(&self) -> usize {
        self.a[0].nrows()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        match ModelFile::parse("m.json", text) {
            Err(Error::Input(s)) => s,
            other => panic!("expected an input error, got {other:?}"),
        }
    }

    #[test]
    fn good_model_parses() {
        let m =
            ModelFile::parse("m.json", r#"{"A": [[[-1, 0], [0, -2]]], "Bd": [[1], [0]]}"#).unwrap();
        assert_eq!(m.n(), 2);
        assert_eq!(m.bd.unwrap().shape(), (2, 1));
    }

    #[test]
    fn each_bad_input_names_its_field() {
        assert!(err(r#"{"B": []}"#).contains("missing key 'A'"));
        assert!(err(r#"{"A": [[[1, 2], [3]]]}"#).contains("A[0][1]: ragged"));
        assert!(err(r#"{"A": [[[1, 0], [0, 1]], [[1]]]}"#).contains("A[1]: is 1×1"));
        assert!(err(r#"{"A": [[[1, "x"], [0, 1]]]}"#).contains("A[0][0][1]: expected a number"));
        assert!(err(r#"{"A": []}"#).contains("A: empty list"));
        assert!(err(r#"{"A": [[[1]]], "Bd": [[1], [2]]}"#).contains("Bd: is 2×1"));
        assert!(err(r#"{"A": [[[1]]], "Bx": 1}"#).contains("unknown key 'Bx'"));
        assert!(err(r#"{"A": [[[1e999]]]}"#).contains("invalid JSON"));
        assert!(err(r#"{"A": [[[NaN]]]}"#).contains("invalid JSON"));
        assert!(err("").contains("invalid JSON"));
        assert!(err(r#"{"A": [[[1]]], "Df": [[1]]}"#).contains("Df: needs C"));
    }
}
