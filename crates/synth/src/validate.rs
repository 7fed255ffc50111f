//! Checks of deserialised synthesis data that [`crate::certificate`] relies on: a design.json
//! is user input, and the certificate indexes and multiplies its matrices without further
//! checks.
//!
//! [`LoopDataRaw`] mirrors [`LoopData`] field for field (same serde names and matrix forms);
//! `#[serde(try_from = "crate::validate::LoopDataRaw")]` on [`LoopData`] makes every
//! deserialised loop pass [`check_loop_data`]. The plant inside is already checked by its own
//! deserialiser ([`Plant`] goes through [`Plant::new`]).

use crate::certificate::LoopData;
use crate::descriptor::Plant;
use crate::SynthError;
use nalgebra::DMatrix;
use serde::Deserialize;

/// The most closed-loop vertices (plant vertices × observer rules × controller rules) a loop may
/// have: each is one LMI of the certificate. The vehicle has 4 × 2 × 2 = 16.
pub const MAX_LOOP_VERTICES: usize = 4096;

/// [`LoopData`] as written in a file, before [`check_loop_data`].
#[derive(Deserialize)]
pub(crate) struct LoopDataRaw {
    plant: Plant,
    #[serde(with = "tsmodel::rows::list")]
    tm: Vec<DMatrix<f64>>,
    #[serde(with = "tsmodel::rows")]
    t_ibar: DMatrix<f64>,
    #[serde(with = "tsmodel::rows::list")]
    k: Vec<DMatrix<f64>>,
    #[serde(default)]
    premise_measured: bool,
    #[serde(default)]
    rule_outputs: Option<crate::certificate::LoopOutputs>,
}

impl TryFrom<LoopDataRaw> for LoopData {
    type Error = SynthError;

    fn try_from(raw: LoopDataRaw) -> Result<Self, SynthError> {
        let data = LoopData {
            plant: raw.plant,
            tm: raw.tm,
            t_ibar: raw.t_ibar,
            k: raw.k,
            premise_measured: raw.premise_measured,
            rule_outputs: raw.rule_outputs,
        };
        check_loop_data(&data)?;
        Ok(data)
    }
}

fn shape(what: String, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<(), SynthError> {
    if m.shape() != (rows, cols) {
        return Err(SynthError::Dimension {
            step: "loop data".into(),
            what: format!(
                "{what} is {}×{}, expected {rows}×{cols}",
                m.nrows(),
                m.ncols()
            ),
        });
    }
    if m.iter().any(|v| !v.is_finite()) {
        return Err(SynthError::NonFinite {
            step: "loop data".into(),
            what,
        });
    }
    Ok(())
}

/// Checks a loop against its (already valid) plant: one `T M_j` per rule, each
/// `(n+s)×(n+s)`; `T Ī` of `(n+s)×n`; one gain `K_k` per rule, each `m×p`; every number
/// finite; at most [`MAX_LOOP_VERTICES`] closed-loop vertices. After this,
/// [`crate::certificate::closed_loop_vertices`] and [`crate::certificate::certify`] cannot
/// index out of bounds or multiply mismatched matrices.
pub fn check_loop_data(data: &LoopData) -> Result<(), SynthError> {
    let pl = &data.plant;
    let (n, s, m, p, r) = (pl.n(), pl.s(), pl.m(), pl.p(), pl.r());
    let ne = n + s;
    let count = |what: &str, got: usize| {
        if got == r {
            Ok(())
        } else {
            Err(SynthError::Dimension {
                step: "loop data".into(),
                what: format!("{got} {what} for {r} plant rules"),
            })
        }
    };
    count("observer matrices tm", data.tm.len())?;
    count("gains k", data.k.len())?;
    for (j, t) in data.tm.iter().enumerate() {
        shape(format!("tm[{j}] (T M_{})", j + 1), t, ne, ne)?;
    }
    shape("t_ibar (T Ī)".into(), &data.t_ibar, ne, n)?;
    for (k, kk) in data.k.iter().enumerate() {
        shape(format!("k[{k}] (K_{})", k + 1), kk, m, p)?;
    }
    // rule-dependent outputs add the output vertex v' and the observer's output rule l (§6b)
    let outputs = if pl.outputs.is_some() {
        pl.vertices.len().saturating_mul(r)
    } else {
        1
    };
    let vertices = pl
        .vertices
        .len()
        .saturating_mul(r)
        .saturating_mul(r)
        .saturating_mul(outputs);
    if vertices > MAX_LOOP_VERTICES {
        return Err(SynthError::Dimension {
            step: "loop data".into(),
            what: format!(
                "{} plant vertices × {r}² rules{} = {vertices} closed-loop vertices, at most {MAX_LOOP_VERTICES} are supported",
                pl.vertices.len(),
                if outputs > 1 { format!(" × {outputs} output pairs") } else { String::new() }
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::{json, Value};

    /// A valid loop in JSON: n = 2, m = 1, p = 2, s = 1, one disturbance, two rules.
    fn valid() -> Value {
        json!({
            "plant": {
                "A": [[[-1.0, 0.0], [0.0, -2.0]], [[-2.0, 1.0], [0.0, -1.0]]],
                "B": [[[1.0], [0.0]], [[1.0], [0.5]]],
                "vertices": [
                    {"rule": 0, "A": [[-1.0, 0.0], [0.0, -2.0]], "B": [[1.0], [0.0]]},
                    {"rule": 1, "A": [[-2.0, 1.0], [0.0, -1.0]], "B": [[1.0], [0.5]]}
                ],
                "C": [[1.0, 0.0], [0.0, 1.0]],
                "Bd": [[0.0], [1.0]],
                "Df": [[1.0], [0.0]]
            },
            "tm": [
                [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
                [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]
            ],
            "t_ibar": [[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]],
            "k": [[[-1.0, 0.0]], [[-1.0, 0.0]]]
        })
    }

    fn read(v: Value) -> Result<LoopData, String> {
        let raw: LoopDataRaw = serde_json::from_value(v).map_err(|e| e.to_string())?;
        LoopData::try_from(raw).map_err(|e| e.to_string())
    }

    #[test]
    fn a_valid_loop_is_accepted_and_closes() {
        let data = read(valid()).unwrap();
        let v =
            crate::certificate::closed_loop_vertices(&data, crate::certificate::Law::Ftc).unwrap();
        assert_eq!(v.len(), 2 * 2 * 2);
    }

    /// Each broken field is refused with a message naming it; without the check, `t_ibar` of
    /// the wrong shape makes the certificate's matrix product panic.
    #[test]
    fn every_broken_field_is_named() {
        let cases: Vec<(&str, Value, &str)> = vec![
            ("/plant/A", json!([]), "no vertex matrices"),
            ("/plant/A/0", json!([[1.0, 2.0]]), "A_1 is 1×2"),
            ("/plant/B", json!([[[1.0], [0.0]]]), "2 A_i but 1 B_i"),
            ("/plant/C", json!([[1.0]]), "C is 1×1"),
            ("/plant/Df", json!([[1.0], [1.0], [0.0]]), "D_f is 3×1"),
            ("/plant/Df", json!([[0.0], [0.0]]), "full column rank"),
            ("/plant/vertices", json!([]), "empty vertex list"),
            ("/plant/vertices/1/rule", json!(7), "names rule 8"),
            // found by the design.json fuzz test: the message's 1-based index overflowed
            (
                "/plant/vertices/1/rule",
                json!(u64::MAX),
                "the plant has 2 rules",
            ),
            (
                "/plant/vertices/0/B",
                json!([[1.0, 2.0], [0.0, 0.0]]),
                "vertex 0",
            ),
            ("/tm", json!([]), "0 observer matrices tm for 2 plant rules"),
            (
                "/tm/1",
                json!([[1.0]]),
                "tm[1] (T M_2) is 1×1, expected 3×3",
            ),
            (
                "/t_ibar",
                json!([[1.0, 0.0]]),
                "t_ibar (T Ī) is 1×2, expected 3×2",
            ),
            ("/k/0", json!([[1.0]]), "k[0] (K_1) is 1×1, expected 1×2"),
            ("/k", json!([[[1.0, 0.0]]]), "1 gains k for 2 plant rules"),
        ];
        for (pointer, value, want) in cases {
            let mut v = valid();
            *v.pointer_mut(pointer).unwrap() = value;
            let e = read(v).unwrap_err();
            assert!(e.contains(want), "{pointer}: {e}");
        }
    }

    #[test]
    fn oversized_plants_are_refused() {
        let mut v = valid();
        let big: Vec<Value> = (0..65).map(|_| v["plant"]["A"][0].clone()).collect();
        v["plant"]["A"] = Value::Array(big);
        let e = read(v).unwrap_err();
        assert!(e.contains("65 rules, at most 64"), "{e}");
    }
}
