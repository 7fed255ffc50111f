//! The vehicle's T–S model (paper (4)–(9), METHOD.md §7): two rules on |α_f|, generalised-bell
//! memberships and per-rule stiffnesses fitted to the magic-formula curves, vertex matrices from
//! (9), stiffness uncertainty (6) as extra vertices, and the paper's own data for comparison.

use crate::{FitParams, SingleTrack, VehicleError, VehicleParams};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tsmodel::fit::{consequents_for, curve_errors, fit_gbell, Bell, Curve, CurveSet, StartResult};
use tsmodel::{RuleBase, TsModel};

/// Vertex matrices of (9) for per-tyre stiffnesses `c_f`, `c_r` (N/rad):
/// `A = [[−2(C_f+C_r)/(mU), −2(C_f a_f − C_r a_r)/(mU²) − 1], [−2(C_f a_f − C_r a_r)/J,
/// −2(C_f a_f² + C_r a_r²)/(J U)]]`, `B = [2C_f/(mU); 2 a_f C_f / J]`.
pub fn vertex_matrices(p: &VehicleParams, c_f: f64, c_r: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let u = p.speed;
    vertex_matrices_at(p, c_f, c_r, [1.0 / u, 1.0 / (u * u)])
}

/// As [`vertex_matrices`], with the speed entering only through `z = [1/U, 1/U²]` as two
/// independent parameters: the matrices are affine in `z`, so a polytope of `z` values gives a
/// polytope of `(A, B)` (issue 13, speed range).
pub fn vertex_matrices_at(
    p: &VehicleParams,
    c_f: f64,
    c_r: f64,
    z: [f64; 2],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (m, j, af, ar) = (p.mass, p.yaw_inertia, p.a_f, p.a_r);
    let [inv_u, inv_u2] = z;
    let a = DMatrix::from_row_slice(
        2,
        2,
        &[
            -2.0 * (c_f + c_r) * inv_u / m,
            -2.0 * (c_f * af - c_r * ar) * inv_u2 / m - 1.0,
            -2.0 * (c_f * af - c_r * ar) / j,
            -2.0 * (c_f * af * af + c_r * ar * ar) * inv_u / j,
        ],
    );
    let b = DMatrix::from_row_slice(2, 1, &[2.0 * c_f * inv_u / m, 2.0 * af * c_f / j]);
    (a, b)
}

/// The corners of a triangle in the `(1/U, 1/U²)` plane that contains every speed of
/// `[u_min, u_max]`: with `z₁ = 1/u_max`, `z₂ = 1/u_min`, the arc `(z, z²)` lies below its chord
/// and above its two end tangents (z² is convex), so it lies in the triangle `(z₁, z₁²)`,
/// `(z₂, z₂²)` and the tangents' intersection `((z₁ + z₂)/2, z₁ z₂)`. One corner when
/// `u_min = u_max`.
pub fn speed_corners(u_min: f64, u_max: f64) -> Vec<[f64; 2]> {
    let (z1, z2) = (1.0 / u_max, 1.0 / u_min);
    if z1 == z2 {
        return vec![[z1, z1 * z1]];
    }
    vec![[z1, z1 * z1], [z2, z2 * z2], [0.5 * (z1 + z2), z1 * z2]]
}

/// Which yaw-rate sensors the vehicle carries and which of them can fail (METHOD.md §7).
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Sensors {
    /// Two yaw-rate gyros `C = [[0, 1], [0, 1]]`, a fault on each: `D_f = I_2` (paper-faithful).
    PaperTwoGyros,
    /// The same two gyros, faults only on gyro 1: `D_f = [1; 0]`.
    RedundantGyro1,
}

/// `(C, D_f)` of a sensor set.
pub fn sensors(s: Sensors) -> (DMatrix<f64>, DMatrix<f64>) {
    let c = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 1.0]);
    let df = match s {
        Sensors::PaperTwoGyros => DMatrix::identity(2, 2),
        Sensors::RedundantGyro1 => DMatrix::from_row_slice(2, 1, &[1.0, 0.0]),
    };
    (c, df)
}

/// The tyre fit: memberships of |α| shared by both axles, per-tyre stiffness per rule.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TyreFit {
    /// Fitted bells, rule 1 = the stiffer (small-slip) rule.
    pub bells: Vec<Bell>,
    /// Per-tyre front stiffness of each rule, C_f1, C_f2 (N/rad).
    pub front_stiffness: Vec<f64>,
    /// Per-tyre rear stiffness of each rule, C_r1, C_r2 (N/rad).
    pub rear_stiffness: Vec<f64>,
    /// RMS error of the per-tyre force over the fit range (N): `[front, rear]`.
    pub rms_error_n: [f64; 2],
    /// Max |error| of the per-tyre force (N): `[front, rear]`.
    pub max_error_n: [f64; 2],
    /// Peak per-tyre force D (N): `[front, rear]`.
    pub peak_force_n: [f64; 2],
    /// Index of the best start.
    pub best_start: usize,
    /// Every start.
    pub starts: Vec<StartResult>,
    /// The samples fitted.
    pub data: CurveSet,
}

/// The deterministic list of LM starts (the fit is multi-modal): a narrow bell at 0 for the
/// stiff rule and a bell at larger slip for the soft rule, over a grid of widths, centres and
/// slopes.
pub fn default_starts(slip_max: f64) -> Vec<Vec<Bell>> {
    let mut starts = Vec::new();
    for &w1 in &[0.2, 0.4] {
        for &c2 in &[0.5, 0.8, 1.2] {
            for &w2 in &[0.2, 0.5] {
                for &b in &[1.0, 2.5] {
                    starts.push(vec![
                        Bell {
                            a: w1 * slip_max,
                            b,
                            c: 0.0,
                        },
                        Bell {
                            a: w2 * slip_max,
                            b,
                            c: c2 * slip_max,
                        },
                    ]);
                }
            }
        }
    }
    starts
}

/// Samples the two tyre curves on `[0, slip_max]` (per tyre, N), each scaled by its D.
pub fn tyre_curves(vehicle: &SingleTrack, fit: &FitParams) -> CurveSet {
    let x: Vec<f64> = (0..fit.samples)
        .map(|j| fit.slip_max * j as f64 / (fit.samples - 1) as f64)
        .collect();
    let curves = vec![
        Curve {
            name: "front".into(),
            values: x.iter().map(|&a| vehicle.front.force(a)).collect(),
            scale: vehicle.front.d,
        },
        Curve {
            name: "rear".into(),
            values: x.iter().map(|&a| vehicle.rear.force(a)).collect(),
            scale: vehicle.rear.d,
        },
    ];
    CurveSet { x, curves }
}

/// Fits memberships and stiffnesses to the magic-formula curves by LM + LS (METHOD.md §7).
pub fn fit_tyres(vehicle: &SingleTrack, fit: &FitParams) -> Result<TyreFit, VehicleError> {
    fit.validate()?;
    let data = tyre_curves(vehicle, fit);
    let result = fit_gbell(&data, &default_starts(fit.slip_max), None)?;
    Ok(TyreFit {
        bells: result.bells,
        front_stiffness: result.consequents[0].clone(),
        rear_stiffness: result.consequents[1].clone(),
        rms_error_n: [result.rms_error[0], result.rms_error[1]],
        max_error_n: [result.max_error[0], result.max_error[1]],
        peak_force_n: [vehicle.front.d, vehicle.rear.d],
        best_start: result.best_start,
        starts: result.starts,
        data,
    })
}

/// The paper's printed bells (7): `(a, b, c) = (0.5077, 0.4748, 3.1893), (5.3907, 0.4356, 0.5633)`.
pub fn paper_bells() -> Vec<Bell> {
    vec![
        Bell {
            a: 0.5077,
            b: 0.4748,
            c: 3.1893,
        },
        Bell {
            a: 5.3907,
            b: 0.4356,
            c: 0.5633,
        },
    ]
}

/// The paper's bells evaluated on our curve, with the best (least-squares) stiffnesses for them.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PaperBellCheck {
    /// "rad" (|α| in radians fed to the bells) or "deg" (|α| in degrees).
    pub reading: String,
    /// Best per-tyre stiffnesses for these memberships, `[rule][front, rear]` (N/rad).
    pub stiffness: Vec<[f64; 2]>,
    /// RMS error (N): `[front, rear]`.
    pub rms_error_n: [f64; 2],
    /// Max |error| (N): `[front, rear]`.
    pub max_error_n: [f64; 2],
    /// μ_1 at |α| = 0 and at the end of the fit range.
    pub mu1_at_ends: [f64; 2],
}

/// Evaluates the paper's (a, b, c) on our curves, reading the premise in radians and in degrees
/// (a bell of x° equals a bell of x rad with a and c divided by 180/π).
pub fn paper_membership_check(data: &CurveSet) -> Vec<PaperBellCheck> {
    let k = 180.0 / std::f64::consts::PI;
    [("rad", 1.0), ("deg", k)]
        .iter()
        .filter_map(|&(reading, factor)| {
            let bells: Vec<Bell> = paper_bells()
                .iter()
                .map(|b| Bell {
                    a: b.a / factor,
                    b: b.b,
                    c: b.c / factor,
                })
                .collect();
            let (theta, _) = consequents_for(&bells, data)?;
            let (rms, max) = curve_errors(&bells, &theta, data);
            let rb = RuleBase::new(bells.iter().map(Bell::membership).collect()).ok()?;
            let ends = [
                rb.weights(0.0).ok()?[0],
                rb.weights(*data.x.last()?).ok()?[0],
            ];
            Some(PaperBellCheck {
                reading: reading.into(),
                stiffness: (0..bells.len())
                    .map(|i| [theta[0][i], theta[1][i]])
                    .collect(),
                rms_error_n: [rms[0], rms[1]],
                max_error_n: [max[0], max[1]],
                mu1_at_ends: ends,
            })
        })
        .collect()
}

/// Every rule's `(A_j)` and `(B_j)` in one realisation of the uncertainty.
pub type RuleMatrices = (Vec<DMatrix<f64>>, Vec<DMatrix<f64>>);

/// The vehicle's T–S models: from the fitted stiffnesses and from Table 1's.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct VehicleTs {
    /// Model with the fitted memberships and stiffnesses (the one the design uses).
    pub fitted: TsModel,
    /// Same memberships, Table 1's stiffnesses (C_f10, C_r10; C_f20, C_r20).
    pub table1: TsModel,
    /// With stiffness uncertainty (6) and/or a speed range: for each rule i its vertices,
    /// C_x0 (1 ± d_i) at every speed corner ([`speed_corners`]), as `(A, B)` pairs; empty when
    /// every d_i is 0 and there is no range.
    #[serde(skip)]
    pub uncertain_vertices: Vec<Vec<(DMatrix<f64>, DMatrix<f64>)>>,
    /// Correlated realisations of all rules, for designs that must hold at every vertex of the
    /// uncertainty: one per speed corner and per choice of deviation sign per rule (the speed
    /// is the same for every rule, the stiffness deviations are independent). Each is
    /// `(A_j, B_j)` for j = 1..r; empty when `uncertain_vertices` is.
    #[serde(skip)]
    pub scenarios: Vec<RuleMatrices>,
}

impl VehicleTs {
    /// Builds both models with disturbance input `B_d = [0; unit/J]` and the given sensors;
    /// the nominal rule matrices are at the vehicle's speed, the vertices cover the stiffness
    /// deviations and, with `range`, every speed of `range.speed`.
    pub fn build(
        vehicle: &SingleTrack,
        fit: &TyreFit,
        sensor_set: Sensors,
        deviation: &[f64],
        range: Option<&crate::OperatingRange>,
    ) -> Result<Self, VehicleError> {
        let p = &vehicle.params;
        let rules = RuleBase::new(fit.bells.iter().map(Bell::membership).collect())?;
        let (c, df) = sensors(sensor_set);
        let bd = DMatrix::from_row_slice(2, 1, &[0.0, vehicle.disturbance_unit / p.yaw_inertia]);
        let make = |stiff: &[(f64, f64)]| -> Result<TsModel, VehicleError> {
            let (a, b): (Vec<_>, Vec<_>) = stiff
                .iter()
                .map(|&(cf, cr)| vertex_matrices(p, cf, cr))
                .unzip();
            Ok(TsModel::new(
                a,
                b,
                c.clone(),
                bd.clone(),
                df.clone(),
                rules.clone(),
            )?)
        };
        let fitted_stiff: Vec<(f64, f64)> = fit
            .front_stiffness
            .iter()
            .copied()
            .zip(fit.rear_stiffness.iter().copied())
            .collect();
        let fitted = make(&fitted_stiff)?;
        let table1 = make(&[(p.c_f10, p.c_r10), (p.c_f20, p.c_r20)])?;
        if let Some(range) = range {
            range.validate(p.speed, vehicle.front.d / p.front_tyre_load())?;
        }
        let corners = match range {
            Some(r) => speed_corners(r.speed[0], r.speed[1]),
            None => vec![[1.0 / p.speed, 1.0 / (p.speed * p.speed)]],
        };
        let signs: Vec<Vec<f64>> = deviation
            .iter()
            .map(|&d| {
                if d == 0.0 {
                    vec![1.0]
                } else {
                    vec![1.0 - d, 1.0 + d]
                }
            })
            .collect();
        let uncertain = range.is_some() || deviation.iter().any(|&d| d != 0.0);
        let (uncertain_vertices, scenarios) = if uncertain {
            let vertices = fitted_stiff
                .iter()
                .zip(&signs)
                .map(|(&(cf, cr), factors)| {
                    corners
                        .iter()
                        .flat_map(|&z| {
                            factors
                                .iter()
                                .map(move |&f| vertex_matrices_at(p, cf * f, cr * f, z))
                        })
                        .collect()
                })
                .collect();
            // every choice of one factor per rule, at every corner
            let mut choices: Vec<Vec<f64>> = vec![Vec::new()];
            for factors in &signs {
                choices = choices
                    .iter()
                    .flat_map(|c| {
                        factors.iter().map(move |&f| {
                            let mut c = c.clone();
                            c.push(f);
                            c
                        })
                    })
                    .collect();
            }
            let mut scenarios = Vec::new();
            for &z in &corners {
                for choice in &choices {
                    let (a, b): (Vec<_>, Vec<_>) = fitted_stiff
                        .iter()
                        .zip(choice)
                        .map(|(&(cf, cr), &f)| vertex_matrices_at(p, cf * f, cr * f, z))
                        .unzip();
                    scenarios.push((a, b));
                }
            }
            (vertices, scenarios)
        } else {
            (Vec::new(), Vec::new())
        };
        Ok(Self {
            fitted,
            table1,
            uncertain_vertices,
            scenarios,
        })
    }
}
