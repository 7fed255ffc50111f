//! `[ts] C` as written: one map for every rule or one per rule (METHOD.md §3d), told apart by
//! nesting, and the per-rule maps checked against the model.

use super::*;

/// `C` as written (METHOD.md §3d): one map for every rule, or one per rule.
#[derive(Clone, Debug, PartialEq, Serialize, schemars::JsonSchema)]
#[serde(untagged)]
pub enum OutputMaps {
    /// `y = C x + D_f f`.
    Common(Vec<Vec<f64>>),
    /// `y = Σ_i μ_i C_i x + D_f f`, one `C_i` per rule.
    PerRule(Vec<Vec<Vec<f64>>>),
}

/// `C` as one `p × n` matrix or a list of them, told apart by nesting (a NaN is kept, to be
/// named as not finite where the matrix is checked).
pub(super) fn output_maps<'de, D: serde::Deserializer<'de>>(d: D) -> Result<OutputMaps, D::Error> {
    use serde::de::Error as _;
    fn numbers<E: serde::de::Error>(entries: Vec<Nested>, what: &str) -> Result<Vec<f64>, E> {
        entries
            .into_iter()
            .map(|e| match e {
                Nested::Number(v) => Ok(v),
                Nested::List(_) => Err(E::custom(format!(
                    "{what}: expected a row of numbers, got a list nested deeper"
                ))),
            })
            .collect()
    }
    fn rows<E: serde::de::Error>(rows: Vec<Nested>, what: &str) -> Result<Vec<Vec<f64>>, E> {
        rows.into_iter()
            .enumerate()
            .map(|(i, row)| match row {
                Nested::List(entries) => numbers(entries, &format!("{what} row {}", i + 1)),
                Nested::Number(_) => Err(E::custom(format!(
                    "{what}: expected a matrix, a list of rows, got a number where row {} belongs",
                    i + 1
                ))),
            })
            .collect()
    }
    let top: Vec<Nested> = Vec::deserialize(d)?;
    // a list of matrices: some entry is a list of lists (so `[[], [[1, 0]]]` is two matrices,
    // the first one empty, and is refused naming C[1])
    let matrix =
        |e: &Nested| matches!(e, Nested::List(r) if matches!(r.first(), Some(Nested::List(_))));
    let row =
        |e: &Nested| matches!(e, Nested::List(r) if matches!(r.first(), Some(Nested::Number(_))));
    let per_rule = top.iter().any(matrix);
    if let (true, Some(r)) = (per_rule, top.iter().position(row)) {
        let m = top.iter().position(matrix).unwrap_or_default();
        return Err(D::Error::custom(format!(
            "C mixes rows and matrices: entry {} is a row of numbers, entry {} a matrix (a list of rows); write one p × n matrix, or one matrix per rule",
            r + 1,
            m + 1
        )));
    }
    if !per_rule {
        return rows(top, "C").map(OutputMaps::Common);
    }
    top.into_iter()
        .enumerate()
        .map(|(k, m)| match m {
            Nested::List(r) => rows(r, &format!("C[{}]", k + 1)),
            Nested::Number(_) => Err(D::Error::custom(format!(
                "C[{}]: expected a matrix, got a number",
                k + 1
            ))),
        })
        .collect::<Result<_, _>>()
        .map(OutputMaps::PerRule)
}

/// A number or a list of them, nested to any depth (to tell a matrix from a list of
/// matrices without losing a NaN, which a generic value type would turn into null).
enum Nested {
    Number(f64),
    List(Vec<Nested>),
}

impl<'de> Deserialize<'de> for Nested {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = Nested;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or a list")
            }
            fn visit_f64<E>(self, v: f64) -> Result<Nested, E> {
                Ok(Nested::Number(v))
            }
            fn visit_i64<E>(self, v: i64) -> Result<Nested, E> {
                Ok(Nested::Number(v as f64))
            }
            fn visit_u64<E>(self, v: u64) -> Result<Nested, E> {
                Ok(Nested::Number(v as f64))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Nested, A::Error> {
                let mut items = Vec::new();
                while let Some(item) = seq.next_element()? {
                    items.push(item);
                }
                Ok(Nested::List(items))
            }
        }
        d.deserialize_any(Visit)
    }
}

impl TsSection {
    /// The per-rule output maps `C_i` (METHOD.md §3d), checked: one per rule of `A`, all of one
    /// shape, finite; `None` for one common `C`.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts] C[k]` and the reason.
    pub fn rule_output_maps(&self, origin: &str) -> Result<Option<Vec<DMatrix<f64>>>, Error> {
        let OutputMaps::PerRule(list) = &self.c else {
            return Ok(None);
        };
        let r = self.a.len();
        if list.len() != r {
            return Err(err(
                origin,
                "C",
                format!(
                    "{} matrices for the {r} rules of A (one C_i per rule, or one C for all)",
                    list.len()
                ),
            ));
        }
        // the certificate over every pair of true and estimated maps has r⁵ vertices here (the
        // plant's vertices are its rules, METHOD.md §6b)
        let vertices = r.saturating_pow(5);
        if vertices > synth::validate::MAX_LOOP_VERTICES {
            return Err(err(
                origin,
                "C",
                format!(
                    "one map per rule for {r} rules: its certificate would have {r}⁵ = {vertices} vertices, at most {} are supported (5 rules)",
                    synth::validate::MAX_LOOP_VERTICES
                ),
            ));
        }
        let maps: Vec<DMatrix<f64>> = (list.iter().enumerate())
            .map(|(i, m)| matrix(origin, &format!("C[{}]", i + 1), m))
            .collect::<Result<_, _>>()?;
        if let Some(k) = maps.iter().position(|m| m.shape() != maps[0].shape()) {
            return Err(err(
                origin,
                &format!("C[{}]", k + 1),
                format!(
                    "is {}×{}, C[1] is {}×{}",
                    maps[k].nrows(),
                    maps[k].ncols(),
                    maps[0].nrows(),
                    maps[0].ncols()
                ),
            ));
        }
        Ok(Some(maps))
    }

    /// The model's `C`: the common map, or with per-rule maps their mean, the reference map of
    /// METHOD.md §3d (it fixes the observer's E; any choice is exact, the mean keeps the
    /// mismatches C_i − C it leaves small).
    pub(super) fn reference_output_map(
        &self,
        origin: &str,
        rules: usize,
    ) -> Result<DMatrix<f64>, Error> {
        match &self.c {
            OutputMaps::Common(rows) => matrix(origin, "C", rows),
            OutputMaps::PerRule(_) => {
                let maps = self.rule_output_maps(origin)?.unwrap_or_default();
                let sum = maps.iter().skip(1).fold(maps[0].clone(), |acc, m| acc + m);
                Ok(sum / rules as f64)
            }
        }
    }
}
