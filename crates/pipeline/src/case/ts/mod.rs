//! `[ts]`: a researcher's own T–S model as the plant (issue 18, item 0). The section holds the
//! rule matrices `A_i, B_i`, the common `C`, `B_d`, `D_f` of METHOD.md §1, the memberships of one
//! scalar premise that is a state (or its absolute value) — or of several (`premises`, the rules
//! the grid of their sets) — each premise's validity domain and an
//! optional campaign over perturbed matrices — or, with `[ts.sector]`, a model derived from the
//! equations with one premise or several (the grid of their corners, METHOD.md §11). The T–S
//! model itself is the simulated plant; the design goes through the same stages as the vehicle's (`design::design_back_end`).
//!
//! ```toml
//! [ts]
//! states = [{ name = "theta", unit = "rad" }, { name = "omega", unit = "rad/s" }]
//! inputs = [{ name = "u", unit = "N" }]
//! A = [[[0.0, 1.0], [17.29, 0.0]], [[0.0, 1.0], [9.36, 0.0]]]
//! B = [[[0.0], [-0.1765]], [[0.0], [-0.0052]]]
//! C = [[1.0, 0.0], [0.0, 1.0]]
//! Bd = [[0.0], [1.0]]
//! Df = [[0.0], [1.0]]
//! memberships = [{ kind = "sector", lo = 0.0, hi = 1.5708, upper = false },
//!                { kind = "sector", lo = 0.0, hi = 1.5708, upper = true }]
//! premise = { name = "|theta|", state = 1, abs = true, domain = [0.0, 1.5359] }
//! ```

mod derive;
mod maps;
mod model;

pub use maps::OutputMaps;

use crate::Error;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tsmodel::{Membership, RuleBase, TsModel};

/// A named signal with its unit (states, inputs, disturbances, sensors).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Named {
    /// Name in reports and trace columns.
    pub name: String,
    /// Unit in reports and trace columns.
    #[serde(default)]
    pub unit: String,
}

impl Named {
    /// `name (unit)`, or the name alone without a unit.
    pub fn column(&self) -> String {
        if self.unit.is_empty() {
            self.name.clone()
        } else {
            format!("{} ({})", self.name, self.unit)
        }
    }
}

/// The premise ξ of the memberships: a state, or its absolute value (a symmetric model such
/// as a pendulum's), valid on `domain`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PremiseSpec {
    /// Name in reports.
    pub name: String,
    /// The state it is (1-based index into `states`); with `expr`, the first state the
    /// expression uses.
    #[serde(default)]
    pub state: usize,
    /// ξ as an expression of the states (`sinc(theta)`), instead of `state` and `abs`; a
    /// `[ts.sector]` case sets it to its premise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expr: Option<String>,
    /// ξ = |x_state| instead of x_state.
    #[serde(default)]
    pub abs: bool,
    /// The premise's states are read from the fault-free sensors (they lie in the row space of
    /// `U C`, METHOD.md §6a): the observer and the controller then weigh their rules as the
    /// plant does, and the certificate needs only the matching vertices. Refused at design
    /// time when a state it uses is not measured.
    #[serde(default)]
    pub measured: bool,
    /// `[lo, hi]`: where the T–S model stands for the plant; a run whose true premise leaves
    /// it is flagged (the certificate says nothing there).
    pub domain: [f64; 2],
    /// This premise's fuzzy sets, in an entry of [`TsSection::premises`] only (one premise
    /// keeps them in [`TsSection::memberships`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub memberships: Vec<Membership>,
}

/// The premise map of a `[ts]` case (`tsmodel::PremiseMap`): ξ = x_k or |x_k|, the same map on
/// the true state (plant) and on the estimate (observer and controller, METHOD.md §4).
#[derive(Clone, Debug)]
pub struct StatePremise {
    /// 0-based state index.
    pub index: usize,
    /// Absolute value.
    pub abs: bool,
    /// ξ as an expression of the states (`premise.expr`), overriding `index` and `abs`.
    pub expr: Option<std::sync::Arc<tsmodel::interval::Expression>>,
    /// Premises 2 … p of a grid rule base: of a `[ts.sector]` case with several premises (its
    /// rules are the grid of their sector pairs), or of `[ts] premises` written by hand.
    pub more: Vec<PremiseTerm>,
}

/// One premise of a grid beyond the first: a state (or its absolute value), or an expression
/// of the states.
#[derive(Clone, Debug)]
pub enum PremiseTerm {
    /// `x_index` or `|x_index|` (0-based).
    State {
        /// 0-based state index.
        index: usize,
        /// Absolute value.
        abs: bool,
    },
    /// An expression of the states (`[ts.sector]`).
    Expr(std::sync::Arc<tsmodel::interval::Expression>),
}

impl PremiseTerm {
    /// The premise at the states `x` (NaN where an expression is undefined: no rule fires).
    #[inline]
    pub fn eval(&self, x: &[f64]) -> f64 {
        match self {
            Self::State { index, abs } => {
                if *abs {
                    x[*index].abs()
                } else {
                    x[*index]
                }
            }
            Self::Expr(e) => e.eval(x).unwrap_or(f64::NAN),
        }
    }

    /// Whether it depends on state `j` (0-based).
    pub fn uses(&self, j: usize) -> bool {
        match self {
            Self::State { index, .. } => *index == j,
            Self::Expr(e) => e.uses(j),
        }
    }
}

impl tsmodel::PremiseMap for StatePremise {
    #[inline]
    fn premise(&self, x: &[f64], _u: &[f64]) -> f64 {
        if let Some(e) = &self.expr {
            // NaN (an expression that cannot be evaluated) lets no rule fire: the run stops
            return e.eval(x).unwrap_or(f64::NAN);
        }
        let v = x[self.index];
        if self.abs {
            v.abs()
        } else {
            v
        }
    }

    #[inline]
    fn premise_count(&self) -> usize {
        1 + self.more.len()
    }

    #[inline]
    fn premises_into(&self, x: &[f64], u: &[f64], out: &mut [f64]) {
        out[0] = self.premise(x, u);
        for (o, e) in out[1..].iter_mut().zip(&self.more) {
            *o = e.eval(x);
        }
    }
}

/// `[ts.campaign]`: Monte Carlo runs of the fixed design on perturbed T–S plants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct TsCampaign {
    /// Runs (`tsftc run` includes the campaign when the section is present).
    pub runs: usize,
    /// Seed.
    pub seed: u64,
    /// ρ: every entry of every simulated `A_i`, `B_i` is multiplied by `1 + ε`, ε ~ U(−ρ, ρ)
    /// drawn independently per entry (the design keeps the nominal matrices).
    pub perturbation: f64,
    /// `[lo, hi]`: the scenario's `x0` is scaled by U(lo, hi).
    pub x0_scale: [f64; 2],
    /// A run passes when its true premise stays in the validity domain and
    /// `max_k |x_k(T)| ≤ settle · max_k |x_k(0)|` (the loop has converged).
    pub settle: f64,
}

impl Default for TsCampaign {
    fn default() -> Self {
        Self {
            runs: 200,
            seed: 1,
            perturbation: 0.1,
            x0_scale: [0.5, 1.5],
            settle: 0.05,
        }
    }
}

/// The `[ts]` section as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TsSection {
    /// Where the matrices come from, for the report.
    #[serde(default)]
    pub source: String,
    /// States, one per row of `A_i`.
    pub states: Vec<Named>,
    /// Controlled inputs, one per column of `B_i`.
    pub inputs: Vec<Named>,
    /// Disturbances, one per column of `B_d` (absent: `d1`, `d2`, … without unit).
    #[serde(default)]
    pub disturbances: Vec<Named>,
    /// Sensors, one per row of `C` (absent: `y1`, `y2`, …).
    #[serde(default)]
    pub sensors: Vec<Named>,
    /// `A_i`, one `n × n` matrix per rule, rows first (derived with `[ts.sector]`).
    #[serde(rename = "A", default)]
    pub a: Vec<Vec<Vec<f64>>>,
    /// `B_i`, one `n × m` matrix per rule (derived with `[ts.sector]`).
    #[serde(rename = "B", default)]
    pub b: Vec<Vec<Vec<f64>>>,
    /// `C`: one `p × n` matrix common to every rule, or one per rule (a sensor whose map
    /// depends on the premise, METHOD.md §3d, §6b), in the order of `A`.
    #[serde(rename = "C", deserialize_with = "maps::output_maps")]
    pub c: OutputMaps,
    /// `B_d`, `n × n_d`.
    #[serde(rename = "Bd")]
    pub bd: Vec<Vec<f64>>,
    /// `D_f`, `p × s`, full column rank.
    #[serde(rename = "Df")]
    pub df: Vec<Vec<f64>>,
    /// One membership per rule, of the premise (derived with `[ts.sector]`; empty for a grid
    /// of several premises, whose sets are in [`TsSection::grid`]).
    #[serde(default)]
    pub memberships: Vec<Membership>,
    /// The premise (derived with `[ts.sector]`).
    #[serde(default)]
    pub premise: PremiseSpec,
    /// Several premises written by hand instead of `premise` and `memberships`, each with its
    /// own `memberships`: the rules are the grid of their sets (`tsmodel::RuleBase::grid`),
    /// premise 1 varying fastest, so `A` and `B` hold Π r_k matrices in that order (Tanaka &
    /// Wang 2001, §2.2). Moved into `premise` and [`TsSection::grid`] when the case is read.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub premises: Vec<PremiseSpec>,
    /// `premises` has been moved into `premise` and [`TsSection::grid`] (they stay as written,
    /// so a campaign's case fingerprint covers every premise and set).
    #[serde(skip)]
    pub premises_derived: bool,
    /// The T–S model built from the plant's quasi-LPV form by sector nonlinearity (METHOD.md
    /// §11) instead of `A`, `B`, `memberships` and `premise`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sector: Option<TsSector>,
    /// What the sector construction proved and checked (set by [`TsSection::derive_sector`]).
    #[serde(skip)]
    pub sector_summary: Option<SectorSummary>,
    /// Every premise of a grid with its fuzzy sets (set by [`TsSection::derive_sector`] for a
    /// `[ts.sector]` case with several premises, by [`TsSection::derive_grid`] for `premises`
    /// written by hand; `premise` is premise 1): the rules are the grid of the sets
    /// (`tsmodel::RuleBase::grid`). Empty for one premise.
    #[serde(skip)]
    pub grid: Vec<(PremiseSpec, Vec<Membership>)>,
    /// The rules' `A_k`, `B_k` by linearising `[ts.equations]` at one operating point per
    /// membership (METHOD.md §11b) instead of writing `A` and `B`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub linearization: Option<TsLinearization>,
    /// What the linearisation computed (set by [`TsSection::derive_linearization`]).
    #[serde(skip)]
    pub linearization_summary: Option<LinearizationSummary>,
    /// Campaign over perturbed matrices; absent: `tsftc run` runs none.
    #[serde(default)]
    pub campaign: Option<TsCampaign>,
    /// The plant's nonlinear dynamics as expressions; present: the simulations run on them
    /// (unless `[simulation] plant = "ts"`) and the campaign perturbs their parameters.
    #[serde(default)]
    pub equations: Option<TsEquations>,
}

/// `[ts.equations]`: `ẋ_i = dx[i]` written in the names of the states, inputs, disturbances
/// and parameters (exmex, the engine of the scenario's formulas: the same functions, constants
/// and operators).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TsEquations {
    /// Named constants (`g = 9.8`).
    #[serde(default)]
    pub parameters: std::collections::BTreeMap<String, f64>,
    /// One expression per state.
    pub dx: Vec<String>,
}

/// `[ts.sector]`: the plant in quasi-LPV form `ẋ = A(z) x + B(z) u + B_d d` with premises
/// `z_k = φ_k(x)` (one, or up to six) on a box of the states (METHOD.md §11). Every formula may
/// use the parameters of `[ts.equations]`, which the section requires: the construction is
/// checked against them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TsSector {
    /// The premise: `{ name, expr }`, an expression of the states (one premise: 2 rules).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub premise: Option<SectorPremise>,
    /// Several premises instead of `premise`: `[{ name, expr }, …]` (at most 6); the rules are
    /// the `2^p` corners of their bounds (Tanaka & Wang 2001, §2.2), premise 1 varying fastest.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub premises: Vec<SectorPremise>,
    /// The validity region: `[lo, hi]` per state, containing the equilibrium 0.
    pub region: Vec<[f64; 2]>,
    /// `A(z)`: n × n expressions of the premise and the parameters.
    #[serde(rename = "A")]
    pub a: Vec<Vec<String>>,
    /// `B(z)`: n × m expressions of the premise and the parameters.
    #[serde(rename = "B")]
    pub b: Vec<Vec<String>>,
    /// `|u_k| ≤ u_max` on the exactness samples and in the membership-rate bound.
    #[serde(default = "default_u_max")]
    pub u_max: f64,
}

fn default_u_max() -> f64 {
    1.0
}

impl TsSector {
    /// The premises, `premise` or `premises` (exactly one of them given).
    ///
    /// # Errors
    /// A sentence saying which keys are wrong.
    pub fn premise_list(&self) -> Result<Vec<SectorPremise>, String> {
        match (&self.premise, self.premises.is_empty()) {
            (Some(p), true) => Ok(vec![p.clone()]),
            (None, false) => Ok(self.premises.clone()),
            (Some(_), false) => Err("give premise (one) or premises (several), not both".into()),
            (None, true) => {
                Err("needs premise = { name, expr } or premises = [{ name, expr }, …]".into())
            }
        }
    }
}

/// The premise of `[ts.sector]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SectorPremise {
    /// Its name (used in `A(z)` and `B(z)`).
    pub name: String,
    /// `φ(x)`.
    pub expr: String,
    /// Read from the fault-free sensors (as `PremiseSpec::measured`, METHOD.md §6a).
    #[serde(default)]
    pub measured: bool,
}

/// What the sector construction of a `[ts.sector]` case proved and checked.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SectorSummary {
    /// Proven bounds `[z̲, z̄]` of the (first) premise on the region (interval arithmetic).
    pub premise_bounds: [f64; 2],
    /// Every premise with its proven bounds, in rule order (one entry for one premise).
    pub premises: Vec<(String, [f64; 2])>,
    /// The region.
    pub region: Vec<[f64; 2]>,
    /// Worst `|f − A(z)x − B(z)u| / (1 + |f|)` on the samples (the rewriting).
    pub rewrite_error: f64,
    /// Worst `|A(z)x + B(z)u − Σ h_c (A_c x + B_c u)| / (1 + |f|)` (affinity in z).
    pub affine_error: f64,
    /// Worst `|f − Σ μ_c(z(x)) (A_c x + B_c u)| / (1 + |f|)` of the model as the design and the
    /// simulations use it (`[ts]`'s rule matrices, rule base and premise map, evaluated as
    /// `sim::run::TsPlant` does) against `[ts.equations]`, on samples of the region: checks
    /// the translation of the construction (the rule order of a grid above all), independently
    /// of `tsmodel::sector`'s own weights.
    pub assembled_error: f64,
    /// Samples of the check (plus the region's corners).
    pub samples: usize,
    /// `|ḣ_c| ≤ φ` on the region for `|u| ≤ u_max` and d = 0 (1/s), or why there is none.
    pub membership_rate_bound: Result<f64, String>,
}

/// `[ts.linearization]`: one operating point per membership (a state vector, in deviation from
/// the equilibrium, with `u = 0`), each at its membership's peak; the rule there is the
/// equations' linearisation through the point (METHOD.md §11b; Teixeira & Żak 1999).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TsLinearization {
    /// `x_k`, one per membership, in the order of `memberships`.
    pub points: Vec<Vec<f64>>,
    /// Optional box `[lo, hi]` per state where the model stands for the plant: the report
    /// states the model's distance from the equations on it, and runs that leave it are
    /// flagged. Empty: the premise's domain alone.
    #[serde(default)]
    pub region: Vec<[f64; 2]>,
}

/// What the linearisation of a `[ts.linearization]` case computed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LinearizationSummary {
    /// The operating points.
    pub points: Vec<Vec<f64>>,
    /// The region (empty: none given).
    pub region: Vec<[f64; 2]>,
    /// Per point, `‖f(x_k, 0) − J_k x_k‖_∞`: the offset a plain Jacobian rule would drop,
    /// which the Teixeira–Żak correction puts back.
    pub dropped_offsets: Vec<f64>,
}

/// Largest relative mismatch a sector construction may have on its samples.
pub const SECTOR_TOLERANCE: f64 = 1e-10;

/// The nonlinear plant of `[ts.equations]` as a `sim::run::Plant`: the expressions compiled once
/// by `tsmodel::interval::Expression`, the engine of `[ts.sector]` and `[ts.linearization]`, so
/// the plant simulated and the plant the T–S model was derived from are the same text read by
/// the same parser with the same functions.
#[derive(Clone, Debug)]
pub struct EquationPlant {
    /// One expression per state over `[x; u; d; parameters]`.
    rhs: Vec<tsmodel::interval::Expression>,
    /// Parameter names, in the order of `parameters`.
    pub names: Vec<String>,
    /// Parameter values (a campaign perturbs them).
    pub parameters: Vec<f64>,
    n: usize,
    m: usize,
    nd: usize,
}

/// Variables `[x; u; d; parameters]` an equation plant evaluates without allocating.
const STACK_VARIABLES: usize = 64;

impl sim::run::Plant for EquationPlant {
    fn n(&self) -> usize {
        self.n
    }
    /// `ẋ_i = dx[i](x, u, d, p)`; NaN when an expression cannot be evaluated (the run then
    /// stops as diverged at the next evaluation).
    fn derivative(&self, x: &[f64], u: &[f64], d: &[f64], dx: &mut [f64]) {
        let total = self.n + self.m + self.nd + self.parameters.len();
        let mut stack = [0.0f64; STACK_VARIABLES];
        let mut heap = Vec::new();
        let all: &mut [f64] = if total <= STACK_VARIABLES {
            &mut stack[..total]
        } else {
            heap.resize(total, 0.0);
            &mut heap
        };
        let (xs, rest) = all.split_at_mut(self.n);
        let (us, rest) = rest.split_at_mut(self.m);
        let (ds, ps) = rest.split_at_mut(self.nd);
        xs.copy_from_slice(&x[..self.n]);
        us.copy_from_slice(&u[..self.m]);
        ds.copy_from_slice(&d[..self.nd]);
        ps.copy_from_slice(&self.parameters);
        for (out, r) in dx.iter_mut().zip(&self.rhs) {
            *out = r.eval(all).unwrap_or(f64::NAN);
        }
    }
}

/// [`Error::Input`] of a derived `[ts.*]` section: `origin: [section] key: what` (no key: the
/// section itself).
fn section_error(origin: &str, section: &str, key: &str, what: String) -> Error {
    let key = if key.is_empty() {
        String::new()
    } else {
        format!(" {key}")
    };
    Error::Input(format!("{origin}: [{section}]{key}: {what}"))
}

/// A matrix as rows, the form `[ts]` writes `A_i` and `B_i` in.
fn matrix_rows(mat: &DMatrix<f64>) -> Vec<Vec<f64>> {
    mat.row_iter()
        .map(|r| r.iter().copied().collect())
        .collect()
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
}

fn err(origin: &str, key: &str, what: impl std::fmt::Display) -> Error {
    Error::Input(format!("{origin}: [ts] {key}: {what}"))
}

/// A matrix from rows, checked: every row as long as the first, finite numbers; `key` names
/// it in messages (`A[2]`).
fn matrix(origin: &str, key: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>, Error> {
    if rows.is_empty() || rows[0].is_empty() {
        return Err(err(origin, key, "empty matrix"));
    }
    let cols = rows[0].len();
    for (i, row) in rows.iter().enumerate() {
        if row.len() != cols {
            return Err(err(
                origin,
                key,
                format!("row {} has {} entries, row 1 has {cols}", i + 1, row.len()),
            ));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(err(
                origin,
                key,
                format!("entry ({}, {}) is not a finite number", i + 1, j + 1),
            ));
        }
    }
    Ok(DMatrix::from_fn(rows.len(), cols, |i, j| rows[i][j]))
}

/// Largest number of rules of a `[ts]` model (a `[ts.sector]` case: 2^p ≤ this, p ≤ 6).
pub const MAX_TS_RULES: usize = 64;

/// Largest number of premises of a grid written by hand (`[ts] premises`): as many as
/// `[ts.sector]` takes (two sets each fill [`MAX_TS_RULES`]).
pub const MAX_TS_PREMISES: usize = 6;

/// Pieces of the validity domain in the coverage proof of [`TsSection::model`].
const COVER_PIECES: usize = 4096;

/// The checks of one premise written in `[ts]` (`key` names it): a state in range (a premise
/// expression only from `[ts.sector]`), a finite domain, never negative for |x|.
fn check_premise(
    origin: &str,
    key: &str,
    p: &PremiseSpec,
    n: usize,
    from_sector: bool,
) -> Result<(), Error> {
    if !p.memberships.is_empty() {
        return Err(err(
            origin,
            &format!("{key}.memberships"),
            "the sets of one premise are [ts] memberships; per-premise sets belong in premises = [...]",
        ));
    }
    if p.expr.is_some() && !from_sector {
        return Err(err(
            origin,
            &format!("{key}.expr"),
            "is set by [ts.sector] (a premise proven on its region); a premise written by hand is a state (state, abs)",
        ));
    }
    if p.state == 0 || p.state > n {
        return Err(err(
            origin,
            &format!("{key}.state"),
            format!("{} is out of range: the states are 1 to {n}", p.state),
        ));
    }
    let [lo, hi] = p.domain;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(err(
            origin,
            &format!("{key}.domain"),
            format!("needs finite lo < hi, got [{lo}, {hi}]"),
        ));
    }
    if p.abs && lo < 0.0 {
        return Err(err(
            origin,
            &format!("{key}.domain"),
            format!(
                "ξ = |x_{}| is never negative, but the domain starts at {lo}",
                p.state
            ),
        ));
    }
    Ok(())
}

/// Proves that `sets` cover `[lo, hi]`: on each of [`COVER_PIECES`] pieces the sum of the
/// grades' lower bounds (exact for quasi-concave grades, `Membership::range_on`) is positive,
/// so some rule fires at every premise value there.
fn prove_cover(
    origin: &str,
    key: &str,
    sets: &[Membership],
    [lo, hi]: [f64; 2],
) -> Result<(), Error> {
    if sets.is_empty() {
        return Err(err(origin, key, "no fuzzy sets"));
    }
    let width = (hi - lo) / COVER_PIECES as f64;
    for k in 0..COVER_PIECES {
        let (xa, xb) = (lo + width * k as f64, lo + width * (k + 1) as f64);
        let lower: f64 = sets.iter().map(|m| m.range_on(xa, xb)[0]).sum();
        // NaN (an undefined grade) counts as not covered
        if lower.is_nan() || lower <= 0.0 {
            return Err(err(
                origin,
                key,
                format!(
                    "do not cover the premise domain [{lo}, {hi}]: no rule is proven to fire on [{xa:.6}, {xb:.6}] (every grade can be 0 there)"
                ),
            ));
        }
    }
    Ok(())
}

impl TsSection {
    /// The states the premise uses (0-based): those of `premise.expr` (and of premises 2 … p
    /// of a grid), or `premise.state`.
    ///
    /// # Errors
    /// As [`TsSection::premise_map`].
    pub fn premise_states(&self, origin: &str) -> Result<Vec<usize>, Error> {
        let map = self.premise_map(origin)?;
        let first = |j: usize| match &map.expr {
            Some(expr) => expr.uses(j),
            None => j == map.index,
        };
        Ok((0..self.states.len())
            .filter(|&j| first(j) || map.more.iter().any(|e| e.uses(j)))
            .collect())
    }

    /// With `premise.measured`: every state the premise uses must be a combination of the
    /// fault-free sensors, the rows of `U C` with `U D_f = 0` (METHOD.md §6a); checked when the
    /// case is read, so the message names the file.
    ///
    /// # Errors
    /// [`Error::Input`] naming `[ts] premise.measured` and the state that is not measured.
    pub fn check_measured(&self, origin: &str, model: &TsModel) -> Result<(), Error> {
        if !self.premise.measured {
            return Ok(());
        }
        let plant =
            synth::descriptor::Plant::from_ts(model, &[]).map_err(|e| err(origin, "model", e))?;
        let uc = synth::structure::analyse(&plant).fault_free_combinations * &plant.c;
        let rank = |m: &DMatrix<f64>| tsmodel::linalg::rank(m, 1e-9);
        for j in self.premise_states(origin)? {
            let mut stacked = uc.clone().insert_row(uc.nrows(), 0.0);
            stacked[(uc.nrows(), j)] = 1.0;
            if uc.nrows() == 0 || rank(&stacked) > rank(&uc) {
                // a grid written by hand names the entry whose state it is
                let key = match self
                    .grid
                    .iter()
                    .position(|(p, _)| p.expr.is_none() && p.state == j + 1)
                {
                    Some(k) if self.sector.is_none() => format!("premises[{}].measured", k + 1),
                    _ => "premise.measured".to_string(),
                };
                return Err(err(
                    origin,
                    &key,
                    format!(
                        "the premise uses '{}', which is not a combination of the fault-free sensors (the rows of U C, U D_f = 0): it can only be estimated; remove `measured`",
                        self.states[j].name
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Names of the disturbances (given, or `d1`, `d2`, …).
    pub fn disturbance_names(&self, nd: usize) -> Vec<Named> {
        default_names(&self.disturbances, nd, "d")
    }

    /// Names of the sensors (given, or `y1`, `y2`, …).
    pub fn sensor_names(&self, p: usize) -> Vec<Named> {
        default_names(&self.sensors, p, "y")
    }

    /// Checks the campaign section.
    ///
    /// # Errors
    /// [`Error::Input`] naming the key.
    pub fn validate_campaign(&self, origin: &str) -> Result<(), Error> {
        let Some(c) = &self.campaign else {
            return Ok(());
        };
        if c.runs == 0 || c.runs > 1_000_000 {
            return Err(err(
                origin,
                "campaign.runs",
                format!("1 to 10⁶, got {}", c.runs),
            ));
        }
        if !(c.perturbation.is_finite() && (0.0..1.0).contains(&c.perturbation)) {
            return Err(err(
                origin,
                "campaign.perturbation",
                format!("a relative size in [0, 1), got {}", c.perturbation),
            ));
        }
        let [lo, hi] = c.x0_scale;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi) {
            return Err(err(
                origin,
                "campaign.x0_scale",
                format!("needs 0 ≤ lo ≤ hi, got [{lo}, {hi}]"),
            ));
        }
        if !(c.settle.is_finite() && c.settle > 0.0) {
            return Err(err(
                origin,
                "campaign.settle",
                format!("must be positive, got {}", c.settle),
            ));
        }
        Ok(())
    }
}

fn default_names(given: &[Named], len: usize, prefix: &str) -> Vec<Named> {
    if given.len() == len {
        given.to_vec()
    } else {
        (1..=len)
            .map(|k| Named {
                name: format!("{prefix}{k}"),
                unit: String::new(),
            })
            .collect()
    }
}

/// Sections that describe the vehicle and therefore cannot appear beside `[ts]`.
pub const VEHICLE_SECTIONS: [&str; 7] = [
    "vehicle",
    "tyre",
    "fit",
    "model",
    "performance",
    "campaign",
    "bank",
];
