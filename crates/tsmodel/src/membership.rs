//! Membership functions and normalised rule weights (paper (7), (12)).

use crate::TsError;
use serde::{Deserialize, Serialize};

/// One membership function of a scalar premise `x`. A closed set, so an enum.
/// Deserialisation runs [`Membership::validate`].
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", try_from = "MembershipRaw")]
pub enum Membership {
    /// Generalised bell `Δ(x) = 1 / (1 + |(x − c)/a|^{2|b|})` (paper (7) read as MATLAB's gbellmf).
    GeneralizedBell {
        /// Half-width.
        a: f64,
        /// Slope exponent.
        b: f64,
        /// Centre.
        c: f64,
    },
    /// Triangle with feet `a`, `c` and peak `b` (`a ≤ b ≤ c`).
    Triangular {
        /// Left foot.
        a: f64,
        /// Peak.
        b: f64,
        /// Right foot.
        c: f64,
    },
    /// Trapezoid with feet `a`, `d` and shoulders `b`, `c` (`a ≤ b ≤ c ≤ d`).
    Trapezoidal {
        /// Left foot.
        a: f64,
        /// Left shoulder.
        b: f64,
        /// Right shoulder.
        c: f64,
        /// Right foot.
        d: f64,
    },
    /// Sector-nonlinearity weight on `[lo, hi]`: `(hi − x)/(hi − lo)` for the lower sector
    /// (`upper = false`) and `(x − lo)/(hi − lo)` for the upper one; clamped to [0, 1].
    Sector {
        /// Lower end of the premise's range.
        lo: f64,
        /// Upper end of the premise's range.
        hi: f64,
        /// The upper sector's weight (else the lower one's).
        upper: bool,
    },
}

/// Mirror of [`Membership`] as written in a file, before [`Membership::validate`].
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
enum MembershipRaw {
    GeneralizedBell { a: f64, b: f64, c: f64 },
    Triangular { a: f64, b: f64, c: f64 },
    Trapezoidal { a: f64, b: f64, c: f64, d: f64 },
    Sector { lo: f64, hi: f64, upper: bool },
}

impl TryFrom<MembershipRaw> for Membership {
    type Error = TsError;

    fn try_from(raw: MembershipRaw) -> Result<Self, TsError> {
        let (m, what) = match raw {
            MembershipRaw::GeneralizedBell { a, b, c } => {
                (Membership::GeneralizedBell { a, b, c }, "generalized_bell")
            }
            MembershipRaw::Triangular { a, b, c } => {
                (Membership::Triangular { a, b, c }, "triangular")
            }
            MembershipRaw::Trapezoidal { a, b, c, d } => {
                (Membership::Trapezoidal { a, b, c, d }, "trapezoidal")
            }
            MembershipRaw::Sector { lo, hi, upper } => {
                (Membership::Sector { lo, hi, upper }, "sector")
            }
        };
        m.validate(what)?;
        Ok(m)
    }
}

impl Membership {
    /// Where the grade is largest: every shape here is quasi-concave (non-decreasing up to this
    /// point, non-increasing after it), which is what makes [`Membership::range_on`] exact.
    pub fn peak(&self) -> f64 {
        match *self {
            Membership::GeneralizedBell { c, .. } => c,
            Membership::Triangular { b, .. } => b,
            Membership::Trapezoidal { b, .. } => b,
            Membership::Sector { lo, hi, upper } => {
                if upper {
                    hi
                } else {
                    lo
                }
            }
        }
    }

    /// `[min, max]` of the grade over `[x_a, x_b]`, exact for a quasi-concave grade: the
    /// minimum is at an end, the maximum at the peak when it lies inside (else at an end).
    /// Widened outward by 1e-12 relative for the rounding of `grade`.
    pub fn range_on(&self, x_a: f64, x_b: f64) -> [f64; 2] {
        let (ga, gb) = (self.grade(x_a), self.grade(x_b));
        let pk = match *self {
            // a trapezoid's plateau [b, c]: the nearest plateau point inside the interval
            Membership::Trapezoidal { b, c, .. } => b.max(x_a).min(c),
            _ => self.peak(),
        };
        let hi = if (x_a..=x_b).contains(&pk) {
            self.grade(pk).max(ga).max(gb)
        } else {
            ga.max(gb)
        };
        let lo = ga.min(gb);
        [(lo * (1.0 - 1e-12)).max(0.0), (hi * (1.0 + 1e-12)).min(1.0)]
    }

    /// Unnormalised grade `Δ(x)` in [0, 1].
    #[inline]
    pub fn grade(&self, x: f64) -> f64 {
        match *self {
            Membership::GeneralizedBell { a, b, c } => {
                // |z|^(2|b|) as exp(2|b| ln|z|): a quarter cheaper than powf, and the runtime
                // evaluates two bells twice per right-hand side (relative difference ≤ 1e-14,
                // tested against powf).
                let z = ((x - c) / a).abs();
                if z == 0.0 {
                    1.0
                } else {
                    1.0 / (1.0 + (2.0 * b.abs() * z.ln()).exp())
                }
            }
            Membership::Triangular { a, b, c } => {
                if x <= a || x >= c {
                    if x == b {
                        1.0
                    } else {
                        0.0
                    }
                } else if x <= b {
                    (x - a) / (b - a)
                } else {
                    (c - x) / (c - b)
                }
            }
            Membership::Trapezoidal { a, b, c, d } => {
                if x < a || x > d {
                    0.0
                } else if x < b {
                    (x - a) / (b - a)
                } else if x <= c {
                    1.0
                } else {
                    (d - x) / (d - c)
                }
            }
            Membership::Sector { lo, hi, upper } => {
                let t = ((x - lo) / (hi - lo)).clamp(0.0, 1.0);
                if upper {
                    t
                } else {
                    1.0 - t
                }
            }
        }
    }

    /// Rejects parameters that make the function undefined (zero width, unordered corners,
    /// non-finite numbers).
    pub fn validate(&self, what: &str) -> Result<(), TsError> {
        let bad = |why: &str| {
            Err(TsError::Membership {
                what: what.to_string(),
                why: why.to_string(),
            })
        };
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match *self {
            Membership::GeneralizedBell { a, b, c } => {
                if !finite(&[a, b, c]) {
                    return bad("non-finite parameter");
                }
                if a == 0.0 {
                    return bad("width a must be non-zero");
                }
                if b == 0.0 {
                    return bad("slope b must be non-zero");
                }
            }
            Membership::Triangular { a, b, c } => {
                if !finite(&[a, b, c]) {
                    return bad("non-finite parameter");
                }
                if !(a <= b && b <= c && a < c) {
                    return bad("needs a ≤ b ≤ c with a < c");
                }
            }
            Membership::Trapezoidal { a, b, c, d } => {
                if !finite(&[a, b, c, d]) {
                    return bad("non-finite parameter");
                }
                if !(a <= b && b <= c && c <= d && a < d) {
                    return bad("needs a ≤ b ≤ c ≤ d with a < d");
                }
            }
            Membership::Sector { lo, hi, .. } => {
                if !finite(&[lo, hi]) {
                    return bad("non-finite parameter");
                }
                if lo >= hi {
                    return bad("needs lo < hi");
                }
            }
        }
        Ok(())
    }
}

/// The rule base: of a scalar premise, rule i fires with `μ_i(ξ) = Δ_i(ξ) / Σ_k Δ_k(ξ)`; of
/// several premises `z = (z_1, …, z_p)` (Tanaka & Wang 2001, §2.2: "IF z_1 is M_1^{i_1} and …
/// and z_p is M_p^{i_p}"), the rules are the grid of the premises' fuzzy sets and
/// `μ_c(z) = Π_k μ_k^{i_k}(z_k)` with each premise's weights normalised, rule `c = Σ_k i_k
/// Π_{l<k} r_l` (premise 1 varies fastest: with two sets per premise, bit k of c is premise k's
/// second set, the corner order of `sector::SectorModel`). Since `Σ_c Π_k μ_k^{i_k} = Π_k Σ_i
/// μ_k^i = 1`, the product is normalised as it stands. Deserialisation goes through
/// [`RuleBase::new`] or [`RuleBase::grid`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RuleBaseRaw")]
pub struct RuleBase {
    /// One membership function per rule (one premise); empty for a grid.
    pub memberships: Vec<Membership>,
    /// The fuzzy sets of each premise, for several premises (empty: one premise); private,
    /// so that every grid is one [`RuleBase::grid`] validated (read it with
    /// [`RuleBase::grid_sets`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    grid: Vec<Vec<Membership>>,
}

/// Mirror of [`RuleBase`] as written in a file, before [`RuleBase::new`].
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RuleBaseRaw {
    #[serde(default)]
    memberships: Vec<Membership>,
    #[serde(default)]
    grid: Vec<Vec<Membership>>,
}

impl TryFrom<RuleBaseRaw> for RuleBase {
    type Error = TsError;

    fn try_from(raw: RuleBaseRaw) -> Result<Self, TsError> {
        match (raw.memberships.is_empty(), raw.grid.is_empty()) {
            (_, true) => RuleBase::new(raw.memberships),
            (true, false) => RuleBase::grid(raw.grid),
            (false, false) => Err(TsError::Membership {
                what: "rule base".into(),
                why: "memberships (one premise) and grid (several) are both given".into(),
            }),
        }
    }
}

/// Largest number of rules of a grid rule base (as `sector::MAX_PREMISES` allows).
pub const MAX_GRID_RULES: usize = 1024;

/// Largest number of premises of a grid rule base.
pub const MAX_GRID_PREMISES: usize = 10;

impl RuleBase {
    /// Validates every membership.
    pub fn new(memberships: Vec<Membership>) -> Result<Self, TsError> {
        if memberships.is_empty() {
            return Err(TsError::Membership {
                what: "rule base".into(),
                why: "no rules".into(),
            });
        }
        for (i, m) in memberships.iter().enumerate() {
            m.validate(&format!("rule {}", i + 1))?;
        }
        Ok(Self {
            memberships,
            grid: Vec::new(),
        })
    }

    /// The grid rule base of several premises, one list of fuzzy sets per premise, every
    /// membership validated. One premise gives the plain rule base of [`RuleBase::new`].
    pub fn grid(sets: Vec<Vec<Membership>>) -> Result<Self, TsError> {
        if sets.len() <= 1 {
            return Self::new(sets.into_iter().next().unwrap_or_default());
        }
        if sets.len() > MAX_GRID_PREMISES {
            return Err(TsError::Membership {
                what: "rule base".into(),
                why: format!("{} premises, at most {MAX_GRID_PREMISES}", sets.len()),
            });
        }
        let mut rules = 1usize;
        for (k, set) in sets.iter().enumerate() {
            if set.is_empty() {
                return Err(TsError::Membership {
                    what: format!("premise {}", k + 1),
                    why: "no fuzzy sets".into(),
                });
            }
            for (i, m) in set.iter().enumerate() {
                m.validate(&format!("premise {}, set {}", k + 1, i + 1))?;
            }
            rules = rules.saturating_mul(set.len());
        }
        if rules > MAX_GRID_RULES {
            return Err(TsError::Membership {
                what: "rule base".into(),
                why: format!("{rules} rules, at most {MAX_GRID_RULES}"),
            });
        }
        Ok(Self {
            memberships: Vec::new(),
            grid: sets,
        })
    }

    /// The fuzzy sets of each premise of a grid (empty: one premise, [`RuleBase::memberships`]).
    pub fn grid_sets(&self) -> &[Vec<Membership>] {
        &self.grid
    }

    /// Number of premises p.
    pub fn premises(&self) -> usize {
        self.grid.len().max(1)
    }

    /// Number of rules r.
    pub fn rules(&self) -> usize {
        if self.grid.is_empty() {
            self.memberships.len()
        } else {
            self.grid.iter().map(Vec::len).product()
        }
    }

    /// Normalised weights `μ_c(z)` of the premises `z` (length [`RuleBase::premises`]) into
    /// `out` (length r), no allocation; an error when no set of some premise fires.
    pub fn weights_at(&self, z: &[f64], out: &mut [f64]) -> Result<(), TsError> {
        check_lengths(z.len(), out.len(), self.premises(), self.rules())?;
        if self.grid.is_empty() {
            return self.weights_into(z[0], out);
        }
        grid_weights(&self.grid, z, out, |m, x| m.grade(x))
    }

    /// A proven enclosure `[min, max]` of every normalised weight `μ_i(x)` for `x ∈ [lo, hi]`
    /// (interval arithmetic on `pieces` sub-intervals: with `Δ_i ∈ [l_i, u_i]` there,
    /// `μ_i ∈ [l_i / (l_i + Σ_{j≠i} u_j), u_i / (u_i + Σ_{j≠i} l_j)]`). `None` when the
    /// grades can all vanish on a piece (the weights are then undefined there).
    pub fn weight_enclosure(&self, lo: f64, hi: f64, pieces: usize) -> Option<Vec<[f64; 2]>> {
        if !self.grid.is_empty() {
            return None; // of one premise only
        }
        let pieces = pieces.max(1);
        let r = self.rules();
        let mut out = vec![[f64::INFINITY, f64::NEG_INFINITY]; r];
        for k in 0..pieces {
            let xa = lo + (hi - lo) * k as f64 / pieces as f64;
            let xb = if k + 1 == pieces {
                hi
            } else {
                lo + (hi - lo) * (k + 1) as f64 / pieces as f64
            };
            let ranges: Vec<[f64; 2]> = self
                .memberships
                .iter()
                .map(|m| m.range_on(xa, xb))
                .collect();
            let (sum_l, sum_u): (f64, f64) = ranges
                .iter()
                .fold((0.0, 0.0), |(a, b), g| (a + g[0], b + g[1]));
            if sum_l <= 0.0 {
                return None;
            }
            for (i, g) in ranges.iter().enumerate() {
                let others_u = sum_u - g[1];
                let others_l = sum_l - g[0];
                let w_lo = if g[0] + others_u > 0.0 {
                    g[0] / (g[0] + others_u)
                } else {
                    0.0
                };
                let w_hi = if g[1] + others_l > 0.0 {
                    g[1] / (g[1] + others_l)
                } else {
                    1.0
                };
                out[i][0] = out[i][0].min(w_lo);
                out[i][1] = out[i][1].max(w_hi.min(1.0));
            }
        }
        Some(out)
    }

    /// Normalised weights `μ_i(x)` written into `out` (length r), no allocation; they satisfy
    /// the convex-sum property (12). If every grade is zero (x outside all supports) the
    /// nearest-by-grade rule cannot be chosen, so an error is returned.
    /// Of one premise only: a grid rule base is refused (use [`RuleBase::weights_at`]).
    #[inline]
    pub fn weights_into(&self, x: f64, out: &mut [f64]) -> Result<(), TsError> {
        if !self.grid.is_empty() {
            return Err(one_value_for_a_grid(self.grid.len()));
        }
        debug_assert_eq!(out.len(), self.memberships.len());
        let mut total = 0.0;
        for (o, m) in out.iter_mut().zip(&self.memberships) {
            *o = m.grade(x);
            total += *o;
        }
        if !(total > 0.0 && total.is_finite()) {
            return Err(TsError::NoRuleFires { premise: x });
        }
        for o in out.iter_mut() {
            *o /= total;
        }
        Ok(())
    }

    /// Normalised weights as a new vector.
    pub fn weights(&self, x: f64) -> Result<Vec<f64>, TsError> {
        let mut out = vec![0.0; self.rules()];
        self.weights_into(x, &mut out)?;
        Ok(out)
    }
}

/// `weights_at` needs one value per premise and one weight per rule.
fn check_lengths(z: usize, out: usize, premises: usize, rules: usize) -> Result<(), TsError> {
    if z == premises && out == rules {
        return Ok(());
    }
    Err(TsError::Membership {
        what: "rule base".into(),
        why: format!(
            "{z} premise values and {out} weights for a rule base of {premises} premises and {rules} rules"
        ),
    })
}

/// The error of a one-premise evaluation on a grid rule base of `premises` premises.
fn one_value_for_a_grid(premises: usize) -> TsError {
    TsError::Membership {
        what: "rule base".into(),
        why: format!(
            "{premises} premises: the weights need every premise (weights_at), not one value"
        ),
    }
}

/// The weights of a grid rule base ([`RuleBase`]): each premise's grades and their total, then
/// per rule the product of the normalised grades; `grade` evaluates one set at one premise.
/// No allocation (the grades are evaluated again in the product, which is cheap for the
/// sector sets a grid comes from and keeps the runtime allocation-free).
#[inline]
fn grid_weights<G>(
    sets: &[Vec<G>],
    z: &[f64],
    out: &mut [f64],
    grade: impl Fn(&G, f64) -> f64,
) -> Result<(), TsError> {
    // per premise 1 / Σ_i Δ_k^i(z_k) (RuleBase::grid admits at most MAX_GRID_PREMISES)
    let mut inv_totals = [0.0f64; MAX_GRID_PREMISES];
    for (k, set) in sets.iter().enumerate() {
        let total: f64 = set.iter().map(|g| grade(g, z[k])).sum();
        if !(total > 0.0 && total.is_finite()) {
            return Err(TsError::NoRuleFires { premise: z[k] });
        }
        inv_totals[k] = 1.0 / total;
    }
    for (c, o) in out.iter_mut().enumerate() {
        let mut rest = c;
        let mut w = 1.0;
        for (k, set) in sets.iter().enumerate() {
            let i = rest % set.len();
            rest /= set.len();
            w *= grade(&set[i], z[k]) * inv_totals[k];
        }
        *o = w;
    }
    Ok(())
}

/// A rule base prepared for evaluation in a loop (the runtime evaluates the weights twice per
/// right-hand side): a generalised bell keeps `1/a` and `2|b|`, so a grade costs one ln, one exp
/// and one division; the weights are normalised with one division. Same values as
/// [`RuleBase::weights_into`] to rounding (tested).
#[derive(Clone, Debug)]
pub struct CompiledRules {
    grades: Vec<CompiledGrade>,
    /// A grid rule base's sets, one list per premise (empty: one premise, `grades`).
    grid: Vec<Vec<CompiledGrade>>,
}

#[derive(Clone, Debug)]
enum CompiledGrade {
    Bell { c: f64, inv_a: f64, two_b: f64 },
    Other(Membership),
}

impl CompiledGrade {
    #[inline]
    fn grade(&self, x: f64) -> f64 {
        match self {
            CompiledGrade::Bell { c, inv_a, two_b } => {
                let z = ((x - c) * inv_a).abs();
                if z == 0.0 {
                    1.0
                } else {
                    1.0 / (1.0 + (two_b * z.ln()).exp())
                }
            }
            CompiledGrade::Other(m) => m.grade(x),
        }
    }
}

impl CompiledRules {
    /// Prepares a (validated) rule base.
    pub fn new(rules: &RuleBase) -> Self {
        let compile = |set: &[Membership]| -> Vec<CompiledGrade> {
            set.iter()
                .map(|m| match *m {
                    Membership::GeneralizedBell { a, b, c } => CompiledGrade::Bell {
                        c,
                        inv_a: 1.0 / a,
                        two_b: 2.0 * b.abs(),
                    },
                    other => CompiledGrade::Other(other),
                })
                .collect()
        };
        Self {
            grades: compile(&rules.memberships),
            grid: rules.grid.iter().map(|set| compile(set)).collect(),
        }
    }

    /// Number of rules.
    pub fn rules(&self) -> usize {
        if self.grid.is_empty() {
            self.grades.len()
        } else {
            self.grid.iter().map(Vec::len).product()
        }
    }

    /// Number of premises.
    pub fn premises(&self) -> usize {
        self.grid.len().max(1)
    }

    /// Normalised weights of the premises `z` into `out`, as [`RuleBase::weights_at`].
    #[inline]
    pub fn weights_at(&self, z: &[f64], out: &mut [f64]) -> Result<(), TsError> {
        check_lengths(z.len(), out.len(), self.premises(), self.rules())?;
        if self.grid.is_empty() {
            return self.weights_into(z[0], out);
        }
        grid_weights(&self.grid, z, out, CompiledGrade::grade)
    }

    /// Normalised weights `μ_i(x)` into `out` (12); an error when no rule fires.
    /// Of one premise (a grid rule base gives an error, as [`RuleBase::weights_into`]).
    #[inline]
    pub fn weights_into(&self, x: f64, out: &mut [f64]) -> Result<(), TsError> {
        if !self.grid.is_empty() {
            return Err(one_value_for_a_grid(self.grid.len()));
        }
        let mut total = 0.0;
        for (o, g) in out.iter_mut().zip(&self.grades) {
            *o = g.grade(x);
            total += *o;
        }
        if !(total > 0.0 && total.is_finite()) {
            return Err(TsError::NoRuleFires { premise: x });
        }
        let inv = 1.0 / total;
        for o in out.iter_mut() {
            *o *= inv;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gbell_is_half_at_c_plus_minus_a_and_one_at_c() {
        for &(a, b, c) in &[
            (0.5077, 0.4748, 3.1893),
            (0.1, 2.0, 0.05),
            (-0.3, -1.5, 1.0),
        ] {
            let m = Membership::GeneralizedBell { a, b, c };
            assert!((m.grade(c + a) - 0.5).abs() < 1e-15);
            assert!((m.grade(c - a) - 0.5).abs() < 1e-15);
            assert_eq!(m.grade(c), 1.0);
        }
    }

    #[test]
    fn gbell_matches_the_powf_form() {
        for &(a, b, c) in &[(0.05, 1.5, 0.0), (0.2, 0.8, 0.3), (-0.3, -1.5, 1.0)] {
            let m = Membership::GeneralizedBell { a, b, c };
            for k in 0..=2000 {
                let x = -2.0 + k as f64 * 0.002;
                let reference = 1.0 / (1.0 + ((x - c) / a).abs().powf(2.0 * f64::abs(b)));
                let g = m.grade(x);
                assert!(
                    (g - reference).abs() <= 1e-14 * reference.max(1e-300) + 1e-300,
                    "x = {x}: {g} vs {reference}"
                );
            }
            assert_eq!(m.grade(1e300), 0.0);
        }
    }

    #[test]
    fn compiled_rules_give_the_rule_base_weights() {
        let rb = RuleBase::new(vec![
            Membership::GeneralizedBell {
                a: 0.0507,
                b: -0.9748,
                c: 0.0013,
            },
            Membership::GeneralizedBell {
                a: 0.21,
                b: 2.3,
                c: 0.31,
            },
            Membership::Triangular {
                a: 0.0,
                b: 0.1,
                c: 0.2,
            },
        ])
        .unwrap();
        let compiled = CompiledRules::new(&rb);
        let (mut a, mut b) = ([0.0; 3], [0.0; 3]);
        for k in 0..=3000 {
            let x = -0.5 + k as f64 * 0.0005;
            rb.weights_into(x, &mut a).unwrap();
            compiled.weights_into(x, &mut b).unwrap();
            for (p, q) in a.iter().zip(&b) {
                assert!((p - q).abs() <= 1e-15, "x = {x}: {a:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn weights_sum_to_one_on_a_grid() {
        let rb = RuleBase::new(vec![
            Membership::GeneralizedBell {
                a: 0.05,
                b: 1.5,
                c: 0.0,
            },
            Membership::GeneralizedBell {
                a: 0.2,
                b: 0.8,
                c: 0.3,
            },
            Membership::Trapezoidal {
                a: -1.0,
                b: 0.0,
                c: 0.1,
                d: 0.4,
            },
        ])
        .unwrap();
        for k in 0..=1000 {
            let x = -0.5 + k as f64 * 1e-3;
            let w = rb.weights(x).unwrap();
            assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-14);
            assert!(w.iter().all(|&v| (0.0..=1.0).contains(&v)));
        }
    }

    #[test]
    fn triangular_trapezoidal_and_sector_shapes() {
        let t = Membership::Triangular {
            a: 0.0,
            b: 1.0,
            c: 3.0,
        };
        assert_eq!(
            (t.grade(0.5), t.grade(1.0), t.grade(2.0), t.grade(4.0)),
            (0.5, 1.0, 0.5, 0.0)
        );
        let z = Membership::Trapezoidal {
            a: 0.0,
            b: 1.0,
            c: 2.0,
            d: 4.0,
        };
        assert_eq!(
            (z.grade(0.5), z.grade(1.5), z.grade(3.0), z.grade(-1.0)),
            (0.5, 1.0, 0.5, 0.0)
        );
        let lo = Membership::Sector {
            lo: -2.0,
            hi: 2.0,
            upper: false,
        };
        let hi = Membership::Sector {
            lo: -2.0,
            hi: 2.0,
            upper: true,
        };
        for x in [-2.0, -0.5, 1.0, 2.0] {
            assert!((lo.grade(x) + hi.grade(x) - 1.0).abs() < 1e-15);
        }
        assert_eq!(hi.grade(1.0), 0.75);
    }

    #[test]
    fn invalid_memberships_are_rejected() {
        assert!(Membership::GeneralizedBell {
            a: 0.0,
            b: 1.0,
            c: 0.0
        }
        .validate("x")
        .is_err());
        assert!(Membership::GeneralizedBell {
            a: 1.0,
            b: f64::NAN,
            c: 0.0
        }
        .validate("x")
        .is_err());
        assert!(Membership::Triangular {
            a: 1.0,
            b: 0.0,
            c: 2.0
        }
        .validate("x")
        .is_err());
        assert!(Membership::Sector {
            lo: 1.0,
            hi: 1.0,
            upper: true
        }
        .validate("x")
        .is_err());
        let rb = RuleBase::new(vec![Membership::Triangular {
            a: 0.0,
            b: 0.5,
            c: 1.0,
        }])
        .unwrap();
        assert!(matches!(rb.weights(5.0), Err(TsError::NoRuleFires { .. })));
    }
}
