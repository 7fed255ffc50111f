//! Sufficient LMI conditions ("relaxations") for the same-premise double sum
//! `Σ_j Σ_k h_j h_k G_jk ≺ 0` for every `h` of the simplex `{h ≥ 0, Σ h = 1}`.
//!
//! They are valid only when both indices carry the same membership vector, i.e. on the
//! estimated-premise loop `A_j + B_j K_k C` (METHOD.md §5); a sum over `μ_i(ξ) μ_j(ξ̂)` with
//! different premises admits none of them and must use every pair.

use lmi::{Expr, LmiError, Problem};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Which sufficient condition replaces `Σ_j Σ_k h_j h_k G_jk ≺ 0`.
///
/// Serialised as a string: `all-pairs`, `tuan`, `liu-zhang`, `polya:D`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Relaxation {
    /// Every pair `G_jk ≺ 0` (quadratic, conservative; Tanaka & Wang 2001, Theorem 2.2 form).
    AllPairs,
    /// Tuan, Apkarian, Narikiyo, Yamamoto (IEEE TFS 9(2), 2001), Theorem 2.2 / paper (36):
    /// `G_jj ≺ 0` and `(2/(r−1)) G_jj + G_jk + G_kj ≺ 0` for every ordered pair `j ≠ k`.
    Tuan,
    /// Liu & Zhang (Automatica 39, 2003), slack matrices: `G_jj ≺ X_jj`,
    /// `G_jk + G_kj ⪯ X_jk + X_jkᵀ` (j < k) and the block matrix `[X_jk] ≺ 0` with
    /// `X_kj = X_jkᵀ`; then `Σ h_j h_k G_jk ⪯ (h ⊗ I)ᵀ [X] (h ⊗ I) ≺ 0`. Imposed here with
    /// every inequality strict (margin), which is sufficient and only margin-more conservative.
    LiuZhang,
    /// Kim & Lee (IEEE TFS 8(5), 2000) as restated by Liu & Zhang (2003): the slack condition of
    /// [`Relaxation::LiuZhang`] with every slack matrix symmetric, `X_kj = X_jk = X_jkᵀ`, so
    /// `G_jk + G_kj ⪯ 2 X_jk` (j < k). A special case of `liu-zhang`, kept as the benchmark's
    /// historical baseline.
    KimLee,
    /// Sala & Ariño (Fuzzy Sets Syst. 158, 2007), Pólya's theorem of degree `D`: every
    /// coefficient of `(Σ_i h_i)^D Σ_j Σ_k h_j h_k G_jk` (a homogeneous polynomial of degree
    /// `D + 2`) is negative definite. Degree 0 is `G_jj ≺ 0`, `G_jk + G_kj ≺ 0`. Each coefficient
    /// is imposed divided by the sum of its weights (a convex combination of the `G_jk`), so the
    /// conditions of degree `D + 1` are convex combinations of those of degree `D`: the feasible
    /// set grows with `D` and tends to the exact one (for a fixed Lyapunov matrix and gains).
    Polya(u32),
    /// Simplex subdivision of level `L`: the membership simplex cut into `2^L` sub-simplices by
    /// `L` rounds of longest-edge bisection; on each, with vertices `v_1 … v_r`, the sum is
    /// `Σ_m Σ_l λ_m λ_l G̃_ml` with `G̃_ml = Σ_j Σ_k v_mj v_lk G_jk` and `λ` in the standard
    /// simplex, and Pólya's degree-0 conditions `G̃_mm ≺ 0`, `G̃_ml + G̃_lm ≺ 0` are imposed
    /// (each a convex combination of the `G_jk`; shared vertices and edges once). A refinement
    /// of a piece only adds convex combinations of its conditions, so the feasible set grows with
    /// `L`, and it tends to the exact one (the pieces shrink). The idea of partitioning the
    /// simplex is in the literature on relaxed PLMIs (e.g. Kruszewski, Sala, Guerra, Ariño, IEEE
    /// TFS 17(3), 2009, for the triangulation of the premise space); the bisection used here is
    /// ours.
    Subdivision(u32),
}

/// The largest Pólya degree accepted (the number of conditions grows as `C(r + D + 1, D + 2)`).
pub const MAX_POLYA_DEGREE: u32 = 40;

/// The largest subdivision level accepted (`2^L` pieces).
pub const MAX_SUBDIVISION_LEVEL: u32 = 12;

impl Relaxation {
    /// The name used in files and on the command line (`polya:3`).
    pub fn name(&self) -> String {
        match self {
            Relaxation::AllPairs => "all-pairs".into(),
            Relaxation::Tuan => "tuan".into(),
            Relaxation::LiuZhang => "liu-zhang".into(),
            Relaxation::KimLee => "kim-lee".into(),
            Relaxation::Polya(d) => format!("polya:{d}"),
            Relaxation::Subdivision(l) => format!("subdivision:{l}"),
        }
    }

    /// Number of matrix inequalities the condition imposes for `r` rules (one vertex
    /// combination).
    pub fn lmi_count(&self, r: usize) -> usize {
        match self {
            Relaxation::AllPairs => r * r,
            Relaxation::Tuan => r + r * r.saturating_sub(1),
            Relaxation::LiuZhang | Relaxation::KimLee => r + r * r.saturating_sub(1) / 2 + 1,
            Relaxation::Polya(d) => multi_indices(r, *d as usize + 2).len(),
            Relaxation::Subdivision(l) => {
                let (vertices, edges) = subdivision_graph(r, *l);
                vertices.len() + edges.len()
            }
        }
    }

    /// Whether the condition needs both indices of `Σ_j Σ_k h_j h_k G_jk` to carry the same
    /// membership vector `h` (METHOD.md §5). Only [`Relaxation::AllPairs`] bounds every term on
    /// its own and so also holds for a sum over `μ_j(ξ) μ̂_k(ξ̂)` with different premises.
    pub fn needs_same_premise(&self) -> bool {
        !matches!(self, Relaxation::AllPairs)
    }

    /// One sentence for reports: why the condition implies `Σ_j Σ_k h_j h_k G_jk ≺ 0` on the
    /// whole simplex, and for which premises it is valid (METHOD.md §5: a same-premise double
    /// sum, i.e. the estimated-premise loop `A_j + B_j K_k C`, for every relaxation but
    /// all-pairs).
    pub fn validity(&self) -> String {
        match self {
            Relaxation::AllPairs => {
                "all-pairs: every term G_jk ≺ 0 is negative on its own and the \
                weights h_j h_k are non-negative, so the sum is negative for any memberships, even \
                when the two indices use different premises (plant and estimate)"
                    .into()
            }
            Relaxation::Tuan => "tuan (Tuan et al. 2001, Thm 2.2): regrouping the sum as \
                Σ h_j² G_jj + Σ_{j<k} h_j h_k (G_jk + G_kj) and bounding the cross terms by the \
                diagonal ones needs h_j h_k = h_k h_j, so it is valid only when both indices \
                carry the same memberships (the estimated-premise loop, METHOD.md §5)"
                .into(),
            Relaxation::LiuZhang => "liu-zhang (Liu & Zhang 2003): the sum is bounded by the \
                quadratic form (h ⊗ I)ᵀ [X_jk] (h ⊗ I) of the slack matrices, which uses the \
                same h on both sides, so it is valid only for a same-premise double sum (the \
                estimated-premise loop, METHOD.md §5)"
                .into(),
            Relaxation::KimLee => "kim-lee (Kim & Lee 2000): the sum is bounded by the \
                quadratic form (h ⊗ I)ᵀ [X_jk] (h ⊗ I) of symmetric slack matrices, which uses \
                the same h on both sides, so it is valid only for a same-premise double sum (the \
                estimated-premise loop, METHOD.md §5)"
                .into(),
            Relaxation::Polya(d) => format!(
                "polya:{d} (Sala & Ariño 2007): multiplying the sum by (Σ h_i)^{d} = 1 and \
                 requiring every coefficient of the resulting homogeneous polynomial in h to be \
                 negative definite is valid because h ≥ 0 and Σ h = 1 with one and the same h in \
                 both indices, so only for a same-premise double sum (the estimated-premise \
                 loop, METHOD.md §5)"
            ),
            Relaxation::Subdivision(l) => format!(
                "subdivision:{l}: the simplex is the union of 2^{l} sub-simplices, on each the \
                 sum is a double sum over the sub-simplex's own barycentric coordinates, and \
                 Pólya's degree-0 conditions there need one and the same h in both indices, so \
                 it is valid only for a same-premise double sum (the estimated-premise loop, \
                 METHOD.md §5)"
            ),
        }
    }
}

impl std::fmt::Display for Relaxation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl std::str::FromStr for Relaxation {
    type Err = String;

    /// Parses `all-pairs`, `tuan`, `liu-zhang` or `polya:D` (D = 0..=[`MAX_POLYA_DEGREE`]).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let expected = "expected all-pairs, tuan, kim-lee, liu-zhang, polya:D (D = 0, 1, 2, …) or subdivision:L (L = 0, 1, …)";
        if let Some(l) = s.strip_prefix("subdivision:") {
            return match l.parse::<u32>() {
                Ok(l) if l <= MAX_SUBDIVISION_LEVEL => Ok(Relaxation::Subdivision(l)),
                Ok(l) => Err(format!(
                    "relaxation '{s}': subdivision level {l} above the limit {MAX_SUBDIVISION_LEVEL}"
                )),
                Err(_) => Err(format!("relaxation '{s}': {expected}")),
            };
        }
        match s {
            "all-pairs" => Ok(Relaxation::AllPairs),
            "tuan" => Ok(Relaxation::Tuan),
            "liu-zhang" => Ok(Relaxation::LiuZhang),
            "kim-lee" => Ok(Relaxation::KimLee),
            _ => match s.strip_prefix("polya:").map(str::parse::<u32>) {
                Some(Ok(d)) if d <= MAX_POLYA_DEGREE => Ok(Relaxation::Polya(d)),
                Some(Ok(d)) => Err(format!(
                    "relaxation '{s}': Pólya degree {d} above the limit {MAX_POLYA_DEGREE}"
                )),
                _ => Err(format!("relaxation '{s}': {expected}")),
            },
        }
    }
}

impl Serialize for Relaxation {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

/// In a file: `"all-pairs"`, `"tuan"`, `"kim-lee"`, `"liu-zhang"`, `"polya:D"` or
/// `"subdivision:L"`.
#[cfg(feature = "schema")]
impl schemars::JsonSchema for Relaxation {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Relaxation".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        schemars::json_schema!({
            "description": "Rule-pair conditions of the double sum: all-pairs, tuan, kim-lee, liu-zhang, polya:D (Pólya of degree D) or subdivision:L (2^L simplex pieces)",
            "type": "string",
            "pattern": "^(all-pairs|tuan|kim-lee|liu-zhang|polya:[0-9]+|subdivision:[0-9]+)$"
        })
    }
}

impl<'de> Deserialize<'de> for Relaxation {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

/// One condition `expr ≺ 0` of a relaxation.
#[derive(Clone, Debug)]
pub(crate) struct Condition {
    pub name: String,
    pub expr: Expr,
}

/// Every multi-index `α ∈ ℕ^r` with `|α| = degree`.
fn multi_indices(r: usize, degree: usize) -> Vec<Vec<usize>> {
    fn rec(r: usize, left: usize, cur: &mut Vec<usize>, out: &mut Vec<Vec<usize>>) {
        if cur.len() + 1 == r {
            cur.push(left);
            out.push(cur.clone());
            cur.pop();
            return;
        }
        for c in (0..=left).rev() {
            cur.push(c);
            rec(r, left - c, cur, out);
            cur.pop();
        }
    }
    let mut out = Vec::new();
    if r > 0 {
        rec(r, degree, &mut Vec::new(), &mut out);
    }
    out
}

/// The sub-simplices of `L` rounds of longest-edge bisection of the standard simplex in `r`
/// dimensions (each as its `r` vertices); ties between equally long edges go to the first pair
/// `(a, b)` in lexicographic order, so the result is deterministic. Vertices are dyadic
/// rationals, exact in f64.
pub fn subdivide_simplex(r: usize, level: u32) -> Vec<Vec<Vec<f64>>> {
    let standard: Vec<Vec<f64>> = (0..r)
        .map(|i| (0..r).map(|j| if i == j { 1.0 } else { 0.0 }).collect())
        .collect();
    let mut pieces = vec![standard];
    if r < 2 {
        return pieces;
    }
    for _ in 0..level {
        let mut next = Vec::with_capacity(2 * pieces.len());
        for piece in pieces {
            let (mut best, mut len) = ((0, 1), -1.0);
            for a in 0..r {
                for b in a + 1..r {
                    let d: f64 = piece[a]
                        .iter()
                        .zip(&piece[b])
                        .map(|(x, y)| (x - y) * (x - y))
                        .sum();
                    if d > len {
                        (best, len) = ((a, b), d);
                    }
                }
            }
            let mid: Vec<f64> = piece[best.0]
                .iter()
                .zip(&piece[best.1])
                .map(|(x, y)| 0.5 * (x + y))
                .collect();
            let mut p1 = piece.clone();
            p1[best.0] = mid.clone();
            let mut p2 = piece;
            p2[best.1] = mid;
            next.push(p1);
            next.push(p2);
        }
        pieces = next;
    }
    pieces
}

/// Distinct vertices and edges of the subdivision: each gives one condition.
type Graph = (Vec<Vec<f64>>, Vec<(Vec<f64>, Vec<f64>)>);

fn subdivision_graph(r: usize, level: u32) -> Graph {
    use std::collections::BTreeSet;
    let key = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<u64>>();
    let (mut seen_v, mut seen_e) = (BTreeSet::new(), BTreeSet::new());
    let (mut vertices, mut edges) = (Vec::new(), Vec::new());
    for piece in subdivide_simplex(r, level) {
        for (m, v) in piece.iter().enumerate() {
            if seen_v.insert(key(v)) {
                vertices.push(v.clone());
            }
            for w in &piece[m + 1..] {
                let (kv, kw) = (key(v), key(w));
                let k = if kv <= kw { (kv, kw) } else { (kw, kv) };
                if seen_e.insert(k) {
                    edges.push((v.clone(), w.clone()));
                }
            }
        }
    }
    (vertices, edges)
}

/// `Σ_j Σ_k v_j w_k G_jk` symmetrised (`½ Σ (v_j w_k + v_k w_j) G_jk`), a convex combination
/// when `v` and `w` lie on the simplex.
fn bilinear(g: &[Vec<Expr>], v: &[f64], w: &[f64]) -> Result<Expr, LmiError> {
    let r = g.len();
    let mut acc: Option<Expr> = None;
    for j in 0..r {
        for k in j..r {
            let term = if j == k {
                let c = v[j] * w[j];
                if c == 0.0 {
                    continue;
                }
                g[j][j].scale(c)
            } else {
                let c = 0.5 * (v[j] * w[k] + v[k] * w[j]);
                if c == 0.0 {
                    continue;
                }
                g[j][k].add(&g[k][j])?.scale(c)
            };
            acc = Some(match acc {
                None => term,
                Some(a) => a.add(&term)?,
            });
        }
    }
    Ok(acc.expect("vertices of the simplex have a non-zero weight"))
}

fn show(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x}")).collect();
    format!("({})", parts.join(", "))
}

/// Multinomial coefficient `|β|! / Π β_i!` in f64 (exact for the degrees allowed here).
fn multinomial(beta: &[usize]) -> f64 {
    let mut num = 1.0;
    let mut k = 0usize;
    for &b in beta {
        for i in 1..=b {
            k += 1;
            num *= k as f64 / i as f64;
        }
    }
    num
}

/// The conditions of `relaxation` for the double sum of `g[j][k]` (each `n × n`, symmetric);
/// slack variables (Liu–Zhang) are added to `prob`. `tag` is appended to every name.
pub(crate) fn conditions(
    relaxation: Relaxation,
    g: &[Vec<Expr>],
    n: usize,
    prob: &mut Problem,
    tag: &str,
) -> Result<Vec<Condition>, LmiError> {
    let r = g.len();
    let mut out = Vec::new();
    let mut push = |name: String, expr: Expr| {
        out.push(Condition {
            name: format!("{name}{tag}"),
            expr,
        })
    };
    match relaxation {
        Relaxation::AllPairs => {
            for (j, row) in g.iter().enumerate() {
                for (k, gjk) in row.iter().enumerate() {
                    push(format!("G_{}{} ≺ 0", j + 1, k + 1), gjk.clone());
                }
            }
        }
        Relaxation::Tuan => {
            let w = if r > 1 { 2.0 / (r as f64 - 1.0) } else { 0.0 };
            for j in 0..r {
                push(format!("G_{0}{0} ≺ 0", j + 1), g[j][j].clone());
            }
            // Every ordered pair j ≠ k: Tuan et al. (2001) Theorem 2.2 needs the condition
            // with G_jj *and*, from the pair (k, j), with G_kk.
            for j in 0..r {
                for k in 0..r {
                    if j != k {
                        let e = g[j][j].scale(w).add(&g[j][k])?.add(&g[k][j])?;
                        push(
                            format!("(2/(r−1)) G_{0}{0} + G_{0}{1} + G_{1}{0} ≺ 0", j + 1, k + 1),
                            e,
                        );
                    }
                }
            }
        }
        Relaxation::LiuZhang | Relaxation::KimLee => {
            let symmetric_slack = relaxation == Relaxation::KimLee;
            let x: Vec<Vec<Option<lmi::Var>>> = (0..r)
                .map(|j| {
                    (0..r)
                        .map(|k| match j.cmp(&k) {
                            std::cmp::Ordering::Equal => {
                                Some(prob.symmetric(&format!("X_{}{}{tag}", j + 1, k + 1), n))
                            }
                            std::cmp::Ordering::Less if symmetric_slack => {
                                Some(prob.symmetric(&format!("X_{}{}{tag}", j + 1, k + 1), n))
                            }
                            std::cmp::Ordering::Less => {
                                Some(prob.full(&format!("X_{}{}{tag}", j + 1, k + 1), n, n))
                            }
                            std::cmp::Ordering::Greater => None,
                        })
                        .collect()
                })
                .collect();
            let xv = |j: usize, k: usize| x[j][k].as_ref().expect("upper triangle").expr();
            for j in 0..r {
                push(
                    format!("G_{0}{0} − X_{0}{0} ≺ 0", j + 1),
                    g[j][j].sub(&xv(j, j))?,
                );
            }
            for j in 0..r {
                for k in j + 1..r {
                    let e = g[j][k].add(&g[k][j])?.sub(&xv(j, k).he()?)?;
                    push(
                        format!(
                            "G_{0}{1} + G_{1}{0} − X_{0}{1} − X_{0}{1}ᵀ ≺ 0",
                            j + 1,
                            k + 1
                        ),
                        e,
                    );
                }
            }
            // lower triangle of [X]: block (j, k), k < j, is X_kjᵀ
            let lower_exprs: Vec<Vec<Expr>> = (0..r)
                .map(|j| {
                    (0..=j)
                        .map(|k| if k == j { xv(j, j) } else { xv(k, j).t() })
                        .collect()
                })
                .collect();
            let lower: Vec<Vec<Option<&Expr>>> = lower_exprs
                .iter()
                .map(|row| row.iter().map(Some).collect())
                .collect();
            push("[X_jk] ≺ 0".into(), Expr::sym_block(&lower)?);
        }
        Relaxation::Polya(d) => {
            let d = d as usize;
            for alpha in multi_indices(r, d + 2) {
                // Σ over (j, k) with α − e_j − e_k ≥ 0 of (D! / (α − e_j − e_k)!) G_jk, divided
                // by the sum of the weights: a convex combination of the G_jk.
                let mut sum_w = 0.0;
                let mut acc: Option<Expr> = None;
                for j in 0..r {
                    for k in j..r {
                        let mut beta = alpha.clone();
                        if beta[j] == 0 {
                            continue;
                        }
                        beta[j] -= 1;
                        if beta[k] == 0 {
                            continue;
                        }
                        beta[k] -= 1;
                        let w = multinomial(&beta);
                        let term = if j == k {
                            sum_w += w;
                            g[j][j].scale(w)
                        } else {
                            // (j, k) and (k, j) both carry weight w
                            sum_w += 2.0 * w;
                            g[j][k].add(&g[k][j])?.scale(w)
                        };
                        acc = Some(match acc {
                            None => term,
                            Some(a) => a.add(&term)?,
                        });
                    }
                }
                let acc = acc.expect("every multi-index of degree ≥ 2 has a pair");
                let label: Vec<String> = alpha.iter().map(|a| a.to_string()).collect();
                push(
                    format!("Pólya degree {d}, coefficient of h^({})", label.join(",")),
                    acc.scale(1.0 / sum_w),
                );
            }
        }
        Relaxation::Subdivision(l) => {
            let (vertices, edges) = subdivision_graph(r, l);
            for v in &vertices {
                push(
                    format!("subdivision {l}, vertex {}", show(v)),
                    bilinear(g, v, v)?,
                );
            }
            for (v, w) in &edges {
                // G̃_vw + G̃_wv, halved: a convex combination of the G_jk
                push(
                    format!("subdivision {l}, edge {} – {}", show(v), show(w)),
                    bilinear(g, v, w)?,
                );
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn names_round_trip_and_the_old_ones_are_stable() {
        for (s, r) in [
            ("all-pairs", Relaxation::AllPairs),
            ("tuan", Relaxation::Tuan),
            ("liu-zhang", Relaxation::LiuZhang),
            ("polya:0", Relaxation::Polya(0)),
            ("polya:12", Relaxation::Polya(12)),
            ("subdivision:5", Relaxation::Subdivision(5)),
            ("kim-lee", Relaxation::KimLee),
        ] {
            assert_eq!(s.parse::<Relaxation>().unwrap(), r);
            assert_eq!(r.name(), s);
            // files carry the same string (Serialize writes `name()`)
            let de: serde::de::value::StrDeserializer<'_, serde::de::value::Error> =
                serde::de::IntoDeserializer::into_deserializer(s);
            assert_eq!(Relaxation::deserialize(de).unwrap(), r);
        }
        for bad in [
            "polya",
            "polya:",
            "polya:-1",
            "polya:x",
            "Tuan",
            "fang",
            "polya:41",
            "subdivision:",
            "subdivision:13",
        ] {
            assert!(bad.parse::<Relaxation>().is_err(), "{bad}");
        }
    }

    #[test]
    fn validity_names_the_relaxation_and_its_premises() {
        for r in [
            Relaxation::AllPairs,
            Relaxation::Tuan,
            Relaxation::LiuZhang,
            Relaxation::KimLee,
            Relaxation::Polya(3),
            Relaxation::Subdivision(2),
        ] {
            let v = r.validity();
            // one sentence, starting with the name the report prints
            assert!(v.starts_with(&r.name()), "{v}");
            let chars: Vec<char> = v.chars().collect();
            let new_sentence = chars
                .windows(3)
                .any(|w| w[0] == '.' && w[1] == ' ' && w[2].is_uppercase());
            assert!(!new_sentence, "{v}");
            // a relaxation that regroups terms says it needs the same premise, and all-pairs
            // says it does not
            assert_eq!(
                v.contains("same memberships") || v.contains("same-premise"),
                r.needs_same_premise(),
                "{v}"
            );
        }
        assert!(!Relaxation::AllPairs.needs_same_premise());
        assert!(Relaxation::Polya(0).needs_same_premise());
    }

    #[test]
    fn subdivisions_cover_the_simplex_and_are_counted() {
        // level 0 is Pólya degree 0: r vertices and r(r−1)/2 edges
        assert_eq!(Relaxation::Subdivision(0).lmi_count(3), 6);
        assert_eq!(Relaxation::Polya(0).lmi_count(3), 6);
        for (r, level) in [(2, 3), (3, 4), (3, 7), (4, 5)] {
            let pieces = subdivide_simplex(r, level);
            assert_eq!(pieces.len(), 1 << level);
            // every vertex on the simplex, every piece non-degenerate, and the volumes (in the
            // first r − 1 coordinates) add up to the simplex's: the pieces tile it
            let mut volume = 0.0;
            for p in &pieces {
                for v in p {
                    assert!(
                        v.iter().all(|x| *x >= 0.0) && (v.iter().sum::<f64>() - 1.0).abs() < 1e-15
                    );
                }
                let m = DMatrix::from_fn(r - 1, r - 1, |i, j| p[j + 1][i] - p[0][i]);
                let vol = m.determinant().abs();
                assert!(vol > 0.0);
                volume += vol;
            }
            let expected = 1.0; // |det| of the standard simplex's edge matrix
            assert!(
                (volume - expected).abs() < 1e-12,
                "r = {r}, L = {level}: {volume}"
            );
        }
        // two rules, level 3: the segment in 8 pieces, 9 vertices and 8 edges
        assert_eq!(Relaxation::Subdivision(3).lmi_count(2), 17);
    }

    #[test]
    fn polya_coefficients_are_convex_combinations_and_counted() {
        // r = 3, degree D: C(r + D + 1, D + 2) monomials of degree D + 2
        assert_eq!(Relaxation::Polya(0).lmi_count(3), 6);
        assert_eq!(Relaxation::Polya(1).lmi_count(3), 10);
        assert_eq!(Relaxation::Polya(2).lmi_count(2), 5);
        // the multinomial weights of (h1 + h2 + h3)^2 sum to 3^2
        let total: f64 = multi_indices(3, 2).iter().map(|b| multinomial(b)).sum();
        assert_eq!(total, 9.0);
        assert_eq!(multinomial(&[2, 1]), 3.0);
    }
}
