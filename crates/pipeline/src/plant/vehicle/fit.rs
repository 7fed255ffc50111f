//! The vehicle's front end, `tsftc fit` (METHOD.md §7): tyre curves → T–S memberships and
//! stiffnesses → vertex matrices, with the comparison against the paper's printed data,
//! `fit.json` and the tyre-fit figure.

use crate::case::Case;
use crate::Error;
use nalgebra::DMatrix;
use report::{Figure, LineStyle, Panel, Series};
use serde::Serialize;
use tsmodel::fit::{evaluate, Bell, StartResult};
use tsmodel::linalg::eigenvalues;
use tsmodel::rows;
use tsmodel::RuleBase;
use vehicle::{
    fit_tyres, paper_membership_check, vertex_matrices, PaperBellCheck, SingleTrack, TyreFit,
    VehicleTs,
};

/// `{front, rear}` pair in the JSON contract.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Axles {
    /// Front axle value.
    pub front: f64,
    /// Rear axle value.
    pub rear: f64,
}

impl From<[f64; 2]> for Axles {
    fn from(v: [f64; 2]) -> Self {
        Self {
            front: v[0],
            rear: v[1],
        }
    }
}

/// Vertex matrices and their eigenvalues.
#[derive(Clone, Debug, Serialize)]
pub struct VertexSet {
    /// Per-tyre stiffnesses `(C_f, C_r)` of each vertex (N/rad).
    pub stiffness: Vec<[f64; 2]>,
    /// A_i as rows.
    #[serde(rename = "A")]
    pub a: Vec<Vec<Vec<f64>>>,
    /// B_i as rows.
    #[serde(rename = "B")]
    pub b: Vec<Vec<Vec<f64>>>,
    /// Eigenvalues of each A_i as `[re, im]`.
    pub vertex_eigenvalues: Vec<Vec<[f64; 2]>>,
    /// Every A_i is Hurwitz.
    pub all_hurwitz: bool,
}

fn vertex_set(
    a: &[DMatrix<f64>],
    b: &[DMatrix<f64>],
    stiffness: Vec<[f64; 2]>,
) -> Result<VertexSet, Error> {
    let mut vertex_eigenvalues = Vec::new();
    for (i, ai) in a.iter().enumerate() {
        let ev = eigenvalues(ai)
            .ok_or_else(|| Error::Failed(format!("eigenvalues of A_{} did not converge", i + 1)))?;
        vertex_eigenvalues.push(ev.iter().map(|z| [z.re, z.im]).collect::<Vec<_>>());
    }
    let all_hurwitz = vertex_eigenvalues
        .iter()
        .all(|v| v.iter().all(|z| z[0] < 0.0));
    Ok(VertexSet {
        stiffness,
        a: a.iter().map(rows::to_rows).collect(),
        b: b.iter().map(rows::to_rows).collect(),
        vertex_eigenvalues,
        all_hurwitz,
    })
}

/// The object written to `fit.json` and printed by `--json`.
#[derive(Clone, Debug, Serialize)]
pub struct FitReport {
    /// Case name.
    pub case: String,
    /// RMS error of the per-tyre force over the fit range (N).
    pub rms_error_n: Axles,
    /// Max |error| (N).
    pub max_error_n: Axles,
    /// Peak per-tyre force D (N).
    pub peak_force_n: Axles,
    /// Magic-formula coefficients `{b, c, d, e}` of one front and one rear tyre.
    pub magic_formula: [vehicle::MagicFormula; 2],
    /// Fitted bells, rule 1 = stiffer rule: `{a, b, c}` on |α| in rad.
    pub memberships: Vec<Bell>,
    /// μ_1 at |α| = 0 and at the end of the fit range.
    pub mu1_at_ends: [f64; 2],
    /// Per-tyre stiffness per rule (N/rad): `{front: [C_f1, C_f2], rear: [C_r1, C_r2]}`.
    pub stiffness: StiffnessPerAxle,
    /// Index of the best LM start.
    pub best_start: usize,
    /// Every start's result.
    pub starts: Vec<StartResult>,
    /// The paper's (a, b, c) evaluated on our curve, premise read in rad and in deg.
    pub paper_memberships: Vec<PaperBellCheck>,
    /// Vertices from the fitted stiffnesses.
    pub fitted: VertexSet,
    /// Vertices from Table 1's stiffnesses.
    pub table1: VertexSet,
    /// Stiffness-uncertainty vertices (6), when any d_i > 0: per rule, C_x0(1 − d_i) and C_x0(1 + d_i).
    pub uncertainty_vertices: usize,
    /// Plain statements of what the data imply.
    pub findings: Vec<String>,
    /// Seconds spent fitting.
    pub fit_seconds: f64,
}

/// Per-axle stiffness lists.
#[derive(Clone, Debug, Serialize)]
pub struct StiffnessPerAxle {
    /// Front, per rule.
    pub front: Vec<f64>,
    /// Rear, per rule.
    pub rear: Vec<f64>,
}

/// The paper's printed A blocks of S_1 and S_2 (§4).
fn paper_printed_a() -> [DMatrix<f64>; 2] {
    [
        DMatrix::from_row_slice(2, 2, &[-6.9425, -0.8758, 26.8958, -7.7952]),
        DMatrix::from_row_slice(2, 2, &[-0.4751, -0.9968, 0.6997, -0.4918]),
    ]
}

/// Everything `fit` computes, kept for later stages.
#[derive(Clone)]
pub struct FitOutcome {
    /// The nonlinear vehicle.
    pub vehicle: SingleTrack,
    /// The tyre fit.
    pub fit: TyreFit,
    /// T–S models.
    pub ts: VehicleTs,
    /// The report.
    pub report: FitReport,
}

/// Runs the fit stage of a case: magic-formula tyre curves fitted by the T–S memberships and
/// stiffnesses (METHOD.md §7), the vehicle's T–S model and its vertices.
///
/// # Errors
/// [`Error::Input`] for a `[ts]` case (its model is given: nothing to fit, and no vehicle to
/// design); [`Error::Failed`] when the fit or the vehicle model fails.
pub fn run_fit(case: &Case) -> Result<FitOutcome, Error> {
    // every vehicle stage starts here: a [ts] case must not silently become the default car
    if case.ts.is_some() {
        return Err(Error::Input(format!(
            "case '{}' has a [ts] section: its T–S model is given, there is nothing to fit (its design, simulation, campaign and run are ts_case's: `tsftc design`, `simulate`, `campaign`, `run` choose them)",
            case.name
        )));
    }
    let input = |e: vehicle::VehicleError| Error::Input(format!("case '{}': {e}", case.name));
    let vehicle =
        SingleTrack::new(&case.vehicle, &case.tyre, case.model.disturbance_unit).map_err(input)?;
    let started = std::time::Instant::now();
    let fit =
        fit_tyres(&vehicle, &case.fit).map_err(|e| Error::Failed(format!("tyre fit: {e}")))?;
    let fit_seconds = started.elapsed().as_secs_f64();
    let ts = VehicleTs::build(
        &vehicle,
        &fit,
        case.model.sensors,
        &case.fit.stiffness_deviation,
        case.model.range.as_ref(),
    )
    .map_err(|e| Error::Failed(format!("T–S model: {e}")))?;
    let p = &case.vehicle;
    let fitted_stiff: Vec<[f64; 2]> = (0..2)
        .map(|i| [fit.front_stiffness[i], fit.rear_stiffness[i]])
        .collect();
    let fitted = vertex_set(&ts.fitted.a, &ts.fitted.b, fitted_stiff)?;
    let table1 = vertex_set(
        &ts.table1.a,
        &ts.table1.b,
        vec![[p.c_f10, p.c_r10], [p.c_f20, p.c_r20]],
    )?;
    let rb = RuleBase::new(fit.bells.iter().map(Bell::membership).collect())
        .map_err(|e| Error::Failed(e.to_string()))?;
    let mu1_at_ends = [
        rb.weights(0.0).map_err(|e| Error::Failed(e.to_string()))?[0],
        rb.weights(case.fit.slip_max)
            .map_err(|e| Error::Failed(e.to_string()))?[0],
    ];
    let mut findings = Vec::new();
    for (i, ev) in table1.vertex_eigenvalues.iter().enumerate() {
        if let Some(z) = ev.iter().find(|z| z[0] >= 0.0) {
            findings.push(format!(
                "With Table 1's stiffnesses, vertex {} (C_f = {}, C_r = {} N/rad) is unstable: eigenvalue {:+.3}. A design that needs Hurwitz vertices (the paper's observer structure) cannot use Table 1's model.",
                i + 1,
                table1.stiffness[i][0],
                table1.stiffness[i][1],
                z[0]
            ));
        }
    }
    let printed = paper_printed_a();
    let (t1a, _) = vertex_matrices(p, p.c_f10, p.c_r10);
    let (t2a, _) = vertex_matrices(p, p.c_f20, p.c_r20);
    let diff = (&printed[0] - &t1a).amax().max((&printed[1] - &t2a).amax());
    findings.push(format!(
        "The paper's printed S_1, S_2 (§4) do not match Table 1: their A blocks differ from eq. (9) with Table 1's stiffnesses by up to {diff:.2} (e.g. printed A_1[2,1] = 26.90, eq. (9) gives {:.2}).",
        t1a[(1, 0)]
    ));
    for check in paper_membership_check(&fit.data) {
        findings.push(format!(
            "The paper's memberships (7), premise read in {}, fit our tyre curves with RMS error {:.0} N front / {:.0} N rear (ours: {:.1} / {:.1} N).",
            check.reading, check.rms_error_n[0], check.rms_error_n[1], fit.rms_error_n[0], fit.rms_error_n[1]
        ));
    }
    if fitted.all_hurwitz {
        findings.push("Both fitted vertices are Hurwitz.".into());
    }
    let report = FitReport {
        case: case.name.clone(),
        rms_error_n: fit.rms_error_n.into(),
        max_error_n: fit.max_error_n.into(),
        peak_force_n: fit.peak_force_n.into(),
        magic_formula: [vehicle.front, vehicle.rear],
        memberships: fit.bells.clone(),
        mu1_at_ends,
        stiffness: StiffnessPerAxle {
            front: fit.front_stiffness.clone(),
            rear: fit.rear_stiffness.clone(),
        },
        best_start: fit.best_start,
        starts: fit.starts.clone(),
        paper_memberships: paper_membership_check(&fit.data),
        fitted,
        table1,
        uncertainty_vertices: ts.uncertain_vertices.iter().map(Vec::len).sum(),
        findings,
        fit_seconds,
    };
    Ok(FitOutcome {
        vehicle,
        fit,
        ts,
        report,
    })
}

/// The tyre-fit figure: force vs slip for each axle (magic formula, T–S fit, linear limit) and
/// the memberships, slip in degrees.
pub fn tyre_figure(outcome: &FitOutcome) -> Figure {
    let deg = 180.0 / std::f64::consts::PI;
    let fit = &outcome.fit;
    let x = &fit.data.x;
    let xd: Vec<f64> = x.iter().map(|v| v * deg).collect();
    let axle_panel = |k: usize, name: &str, mf: &vehicle::MagicFormula, stiffness: &[f64]| {
        let ts: Vec<f64> = x
            .iter()
            .map(|&a| evaluate(&fit.bells, stiffness, a).unwrap_or(f64::NAN))
            .collect();
        let limit = 1.15 * mf.d;
        let (lx, ly): (Vec<f64>, Vec<f64>) = x
            .iter()
            .map(|&a| (a * deg, mf.initial_slope() * a))
            .take_while(|&(_, f)| f <= limit)
            .unzip();
        Panel {
            title: format!("{name} tyre: RMS error {:.1} N", fit.rms_error_n[k]),
            x_label: "slip angle |α| (deg)".into(),
            y_label: "lateral force per tyre (N)".into(),
            series: vec![
                Series {
                    label: "magic formula".into(),
                    x: xd.clone(),
                    y: fit.data.curves[k].values.clone(),
                    style: LineStyle::solid(0),
                },
                Series {
                    label: "T–S fit".into(),
                    x: xd.clone(),
                    y: ts,
                    style: LineStyle::dashed(1),
                },
                Series {
                    label: "linear C_x10·α".into(),
                    x: lx,
                    y: ly,
                    style: LineStyle::dashed(7),
                },
            ],
            y_range: Some((0.0, limit)),
        }
    };
    let rb = RuleBase::new(fit.bells.iter().map(Bell::membership).collect()).ok();
    let mu: Vec<Vec<f64>> = x
        .iter()
        .map(|&a| {
            rb.as_ref()
                .and_then(|r| r.weights(a).ok())
                .unwrap_or(vec![f64::NAN; 2])
        })
        .collect();
    let membership_panel = Panel {
        title: "memberships of |α_f|".into(),
        x_label: "slip angle |α| (deg)".into(),
        y_label: "μ_i (-)".into(),
        series: vec![
            Series {
                label: "μ_1 (stiff rule)".into(),
                x: xd.clone(),
                y: mu.iter().map(|m| m[0]).collect(),
                style: LineStyle::solid(2),
            },
            Series {
                label: "μ_2 (soft rule)".into(),
                x: xd.clone(),
                y: mu.iter().map(|m| m[1]).collect(),
                style: LineStyle::solid(3),
            },
        ],
        y_range: Some((0.0, 1.05)),
    };
    Figure {
        name: "tyre-fit".into(),
        panels: vec![
            axle_panel(0, "front", &outcome.vehicle.front, &fit.front_stiffness),
            axle_panel(1, "rear", &outcome.vehicle.rear, &fit.rear_stiffness),
            membership_panel,
        ],
        columns: 3,
        width: 1500,
        height: 450,
    }
}

/// The readable summary.
pub fn summary(o: &FitOutcome) -> String {
    let r = &o.report;
    let m = &o.ts.fitted;
    let mut s = format!("tyre fit ({}): {:.2} s\n", r.case, r.fit_seconds);
    s += &format!(
        "  T–S model: r = {} rules, n = {}, m = {}, p = {} outputs, s = {} fault channels\n",
        m.r(),
        m.n(),
        m.m(),
        m.p(),
        m.s()
    );
    for (i, b) in r.memberships.iter().enumerate() {
        s += &format!(
            "  rule {}: bell a = {:.4}, b = {:.4}, c = {:.4} rad; C_f = {:.0}, C_r = {:.0} N/rad\n",
            i + 1,
            b.a,
            b.b,
            b.c,
            r.stiffness.front[i],
            r.stiffness.rear[i]
        );
    }
    s += &format!(
        "  RMS error {:.1} N front, {:.1} N rear (max {:.1} / {:.1} N; peak force {:.0} / {:.0} N)\n",
        r.rms_error_n.front, r.rms_error_n.rear, r.max_error_n.front, r.max_error_n.rear, r.peak_force_n.front, r.peak_force_n.rear
    );
    for f in &r.findings {
        s += &format!("  * {f}\n");
    }
    s
}
