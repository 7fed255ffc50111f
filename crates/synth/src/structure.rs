//! Structural facts of the sensor set (METHOD.md §3a, §3b): which combinations of the sensors
//! are fault-free, whether the state is observable/detectable from them, and what that means
//! for the observer's state estimate and the FTC law.

use crate::descriptor::Plant;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use tsmodel::linalg::{eigenvalues, left_null_space, rank};

/// Observability of one rule from the fault-free outputs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RuleObservability {
    /// Rule (1-based in reports).
    pub rule: usize,
    /// (A_j, U C) observable.
    pub observable: bool,
    /// (A_j, U C) detectable (every unobservable mode stable).
    pub detectable: bool,
}

/// The structural analysis.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Structure {
    /// Sensors p and fault channels s.
    pub outputs: usize,
    /// Fault channels.
    pub fault_channels: usize,
    /// U ((p − s) × p): rows span the left null space of D_f; U y is fault-free.
    #[serde(with = "tsmodel::rows")]
    pub fault_free_combinations: DMatrix<f64>,
    /// Per rule.
    pub rules: Vec<RuleObservability>,
    /// The state estimate can use the measurements (p > s and (A_j, U C) detectable for all j).
    pub estimate_uses_sensors: bool,
    /// Plain-language statements for reports.
    pub statements: Vec<String>,
}

/// PBH test on the modes of `a` with `Re λ ≥ −tol_stable` (detectability) or all modes
/// (observability).
fn pbh(a: &DMatrix<f64>, c: &DMatrix<f64>, only_unstable: bool) -> bool {
    let n = a.nrows();
    if c.nrows() == 0 {
        return only_unstable && eigenvalues(a).is_some_and(|ev| ev.iter().all(|z| z.re < 0.0));
    }
    let Some(ev) = eigenvalues(a) else {
        return false;
    };
    ev.iter()
        .filter(|z| !only_unstable || z.re >= 0.0)
        .all(|z| {
            // rank [A − λI; C] over ℂ via the real 2n × 2n embedding
            let mut m = DMatrix::zeros(2 * (n + c.nrows()), 2 * n);
            let shifted_re = a - DMatrix::identity(n, n) * z.re;
            let im = DMatrix::identity(n, n) * (-z.im);
            m.view_mut((0, 0), (n, n)).copy_from(&shifted_re);
            m.view_mut((0, n), (n, n)).copy_from(&(-&im));
            m.view_mut((n, 0), (n, n)).copy_from(&im);
            m.view_mut((n, n), (n, n)).copy_from(&shifted_re);
            m.view_mut((2 * n, 0), c.shape()).copy_from(c);
            m.view_mut((2 * n + c.nrows(), n), c.shape()).copy_from(c);
            rank(&m, 1e-10) == 2 * n
        })
}

/// Analyses the sensor set of a plant.
pub fn analyse(plant: &Plant) -> Structure {
    let (p, s) = (plant.p(), plant.s());
    let u = left_null_space(&plant.df, 1e-12);
    let uc = &u * &plant.c;
    let rules: Vec<RuleObservability> = plant
        .a
        .iter()
        .enumerate()
        .map(|(j, a)| RuleObservability {
            rule: j + 1,
            observable: u.nrows() > 0 && pbh(a, &uc, false),
            detectable: pbh(a, &uc, true),
        })
        .collect();
    let estimate_uses_sensors = u.nrows() > 0 && rules.iter().all(|r| r.detectable);
    let mut statements = Vec::new();
    if u.nrows() == 0 {
        statements.push(format!(
            "Every one of the {p} sensors can carry its own fault (s = p = {s}): no combination of the measurements is fault-free. \
             The observer's state estimate therefore cannot use the sensors at all; it is an open-loop simulation of the T–S model driven by the known input, \
             y only enters the fault estimate. The FTC law u = K(y − D_f f̂) reduces to u = K C x̂ and does not use the sensors either: \
             'fault tolerance' here is the plant running on a model-based estimate, which needs Hurwitz vertices and gives identical inputs with and without faults."
        ));
    } else {
        statements.push(format!(
            "{} fault-free combination(s) of the {p} sensors exist (U y with U D_f = 0); the output-injection observer uses them for the state.",
            u.nrows()
        ));
        for r in &rules {
            let what = if r.observable {
                "observable"
            } else if r.detectable {
                "detectable but not observable"
            } else {
                "NOT detectable"
            };
            statements.push(format!(
                "Rule {}: (A_j, U C) is {what} from the fault-free outputs.",
                r.rule
            ));
        }
    }
    Structure {
        outputs: p,
        fault_channels: s,
        fault_free_combinations: u,
        rules,
        estimate_uses_sensors,
        statements,
    }
}
