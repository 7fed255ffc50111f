//! What a `[ts]` case's report says of its plant: the premise and how it is read, how far the
//! T–S model is from `[ts.equations]`, the matrices, and the plant's section of the report.

use super::TsFrontEnd;
use crate::case::ts::{EquationPlant, Named, StatePremise, TsSection};
use crate::design::DesignFile;
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use report::Section;
use sim::run::TsPlant;

/// How far the T–S model is from `[ts.equations]` inside the validity domain, in words: the
/// premise's state swept over its domain (201 points, both signs for |x_k|; several premises
/// written by hand: a product grid of their states, ~4000 points), the other states 0, each
/// input 0 and 1, d = 0; `None` without equations. A sector-nonlinearity model is
/// exact (up to rounding), a model like Tanaka & Wang's pendulum an approximation.
pub fn equation_mismatch(front: &TsFrontEnd) -> Option<String> {
    let eq = front.equations.as_ref()?;
    if let Some(sector) = &front.section.sector_summary {
        return Some(format!(
            "the T–S model equals them on the region (sector nonlinearity, METHOD.md §11): max relative mismatch {:.1e} of the quasi-LPV form, {:.1e} of the corner models and {:.1e} of the model as designed and simulated (its rules, weights and premise map) on {} samples and the region's corners",
            sector.rewrite_error, sector.affine_error, sector.assembled_error, sector.samples
        ));
    }
    let m = &front.model;
    let ts = TsPlant {
        model: m,
        premise: &front.premise,
    };
    if let Some(lin) = &front.section.linearization_summary {
        if !lin.region.is_empty() {
            return Some(region_mismatch(eq, &ts, &lin.region, lin.points.len()));
        }
    }
    // premise 1, or every premise of a grid written by hand: a product grid over their
    // domains, both signs for |x_k| (201 points for one premise, ~4000 in all for several)
    let sec = &front.section;
    let premises: Vec<&crate::case::ts::PremiseSpec> = if sec.grid.is_empty() {
        vec![&sec.premise]
    } else {
        sec.grid.iter().map(|(spec, _)| spec).collect()
    };
    // ~4000 points in all for several premises, counting both signs of an |x_k| axis
    let signs = premises.iter().filter(|p| p.abs).count() as i32;
    let per_axis = if premises.len() == 1 {
        201
    } else {
        ((4000.0 / 2f64.powi(signs))
            .powf(1.0 / premises.len() as f64)
            .floor() as usize)
            .max(2)
    };
    let axes: Vec<Vec<f64>> = premises
        .iter()
        .map(|p| {
            let [lo, hi] = p.domain;
            (0..per_axis)
                .map(|k| lo + (hi - lo) * k as f64 / (per_axis - 1) as f64)
                .flat_map(|v| if p.abs { vec![v, -v] } else { vec![v] })
                .collect()
        })
        .collect();
    let (n, nd) = (m.n(), m.nd());
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    let d = vec![0.0; nd];
    let mut at = vec![0usize; axes.len()];
    'grid: loop {
        let mut x = vec![0.0; n];
        for ((p, axis), &i) in premises.iter().zip(&axes).zip(&at) {
            x[p.state - 1] = axis[i];
        }
        mismatch_at(eq, &ts, &x, &d, &mut worst, &mut scale);
        for (i, axis) in at.iter_mut().zip(&axes) {
            *i += 1;
            if *i < axis.len() {
                continue 'grid;
            }
            *i = 0;
        }
        break;
    }
    let what = if premises.len() == 1 {
        "the premise's state swept over its domain".to_string()
    } else {
        format!(
            "the {} premises' states on a grid of their domains",
            premises.len()
        )
    };
    Some(format!(
        "the T–S model differs from them by max |ẋ_eq − ẋ_TS| = {worst:.3e} ({:.1} % of max |ẋ_eq| = {scale:.3e}) on {what} (other states 0, each input 0 and 1)",
        100.0 * worst / scale.max(f64::MIN_POSITIVE)
    ))
}

/// At the state `x`, with each input 0 and then each unit input (d as given): the worst
/// `|ẋ_eq − ẋ_TS|` into `worst`, the largest `|ẋ_eq|` into `scale`.
fn mismatch_at(
    eq: &EquationPlant,
    ts: &TsPlant<'_, StatePremise>,
    x: &[f64],
    d: &[f64],
    worst: &mut f64,
    scale: &mut f64,
) {
    use sim::run::Plant as _;
    let (n, nu) = (x.len(), ts.model.m());
    let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
    for input in 0..=nu {
        let mut u = vec![0.0; nu];
        if input < nu {
            u[input] = 1.0;
        }
        eq.derivative(x, &u, d, &mut a);
        ts.derivative(x, &u, d, &mut b);
        for (ai, bi) in a.iter().zip(&b) {
            *worst = worst.max((ai - bi).abs());
            *scale = scale.max(ai.abs());
        }
    }
}

/// Samples of a linearisation's region (METHOD.md §11b).
pub const REGION_SAMPLES: usize = 4000;

/// The distance of a linearised T–S model from the equations on its region, in words:
/// [`REGION_SAMPLES`] uniform samples of the box plus its corners, each input 0 and 1, d = 0.
fn region_mismatch(
    eq: &EquationPlant,
    ts: &TsPlant<'_, StatePremise>,
    region: &[[f64; 2]],
    points: usize,
) -> String {
    let n = region.len();
    let nd = ts.model.nd();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let corners = 1usize << n.min(12);
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    let d = vec![0.0; nd];
    let mut x = vec![0.0; n];
    for k in 0..REGION_SAMPLES + corners {
        for (j, (xj, [lo, hi])) in x.iter_mut().zip(region).enumerate() {
            *xj = if k < REGION_SAMPLES {
                rng.random_range(*lo..=*hi)
            } else if (k - REGION_SAMPLES) >> j & 1 == 1 {
                *hi
            } else {
                *lo
            };
        }
        mismatch_at(eq, ts, &x, &d, &mut worst, &mut scale);
    }
    format!(
        "the T–S model (linearisations at {points} operating points, METHOD.md §11b) differs from them by max |ẋ_eq − ẋ_TS| = {worst:.3e} ({:.1} % of max |ẋ_eq| = {scale:.3e}) on {REGION_SAMPLES} samples of the region and its corners (each input 0 and 1)",
        100.0 * worst / scale.max(f64::MIN_POSITIVE)
    )
}

/// A premise in words: `name = expr` (its expression, `|x_k|` or `x_k` by the state's name), or
/// the expression alone when the name is empty or the same.
fn premise_label(section: &TsSection, p: &crate::case::ts::PremiseSpec) -> String {
    let state = &section.states[p.state - 1].name;
    let expr = if let Some(text) = &p.expr {
        text.clone()
    } else if p.abs {
        format!("|{state}|")
    } else {
        state.clone()
    };
    if p.name.is_empty() || p.name == expr {
        expr
    } else {
        format!("{} = {expr}", p.name)
    }
}

/// Whether the premise is a combination of the fault-free measurements (the rows of `U C`,
/// METHOD.md §3b), in words: it is always scheduled on the estimate x̂ in the observer and
/// controller and on the true state in the plant.
pub fn premise_statement(front: &TsFrontEnd, design: &DesignFile) -> String {
    let p = &front.section.premise;
    let n = front.model.n();
    let u = &design.structure.fault_free_combinations;
    let uc = u * &front.model.c;
    // the states the premise depends on: each must lie in the row space of U C
    let used = front
        .section
        .premise_states("[ts]")
        .unwrap_or_else(|_| vec![p.state - 1]);
    let stacked = DMatrix::from_fn(uc.nrows() + used.len(), n, |i, j| {
        if i < uc.nrows() {
            uc[(i, j)]
        } else if used[i - uc.nrows()] == j {
            1.0
        } else {
            0.0
        }
    });
    // with per-rule output maps the reference C is no sensor's map: nothing is claimed measured
    let measured = front.rule_c.is_none()
        && uc.nrows() > 0
        && tsmodel::linalg::rank(&stacked, 1e-9) == tsmodel::linalg::rank(&uc, 1e-9);
    let named = premise_label(&front.section, p);
    let what = match &front.section.sector_summary {
        Some(sector) if sector.premises.len() > 1 => format!(
            "{} premises, each proven on the region {:?} by interval arithmetic: {}; the {} rules are the corners of their bounds (sector nonlinearity, Tanaka & Wang 2001 §2.2, METHOD.md §11; {})",
            sector.premises.len(),
            sector.region,
            (front.section.grid.iter().zip(&sector.premises))
                .map(|((spec, _), (name, [lo, hi]))| format!(
                    "{name} = {} in [{lo:.6}, {hi:.6}]",
                    spec.expr.as_deref().unwrap_or(name)
                ))
                .collect::<Vec<_>>()
                .join(", "),
            front.model.r(),
            match &sector.membership_rate_bound {
                Ok(phi) => format!("membership rates |ḣ| ≤ {phi:.4} 1/s there for |u| within u_max"),
                Err(why) => format!("no membership-rate bound: {why}"),
            }
        ),
        Some(sector) => format!(
            "{named}, proven in [{:.6}, {:.6}] on the region {:?} by interval arithmetic (sector nonlinearity, METHOD.md §11; {})",
            p.domain[0],
            p.domain[1],
            sector.region,
            match &sector.membership_rate_bound {
                Ok(phi) => format!("membership rates |ḣ| ≤ {phi:.4} 1/s there for |u| within u_max"),
                Err(why) => format!("no membership-rate bound: {why}"),
            }
        ),
        None => match &front.section.linearization_summary {
            Some(lin) => format!(
                "{named} (state {}), valid on [{}, {}]; one rule per operating point, each the equations' linearisation through it (Teixeira–Żak, METHOD.md §11b) at {:?}{}",
                p.state,
                p.domain[0],
                p.domain[1],
                lin.points,
                if lin.region.is_empty() {
                    String::new()
                } else {
                    format!(", model stated for the region {:?}", lin.region)
                }
            ),
            None if !front.section.grid.is_empty() => format!(
                "{} premises written by hand: {}; the {} rules are the grid of their sets, premise 1 varying fastest (Tanaka & Wang 2001, §2.2)",
                front.section.grid.len(),
                (front.section.grid.iter())
                    .map(|(spec, sets)| {
                        format!(
                            "{} (state {}, {} sets), valid on [{}, {}]",
                            premise_label(&front.section, spec),
                            spec.state,
                            sets.len(),
                            spec.domain[0],
                            spec.domain[1]
                        )
                    })
                    .collect::<Vec<_>>()
                    .join(", "),
                front.model.r()
            ),
            None => format!(
                "{named} (state {}), valid on [{}, {}]",
                p.state, p.domain[0], p.domain[1]
            ),
        },
    };
    let how = if design.measured_premise.is_some() {
        "measured by fault-free sensors and read from them: the observer and the controller take its states from the rows of U C and weigh their rules as the plant does, so the certificate has only the vertices whose observer rule is the plant's (METHOD.md §6a)"
    } else if measured {
        "measured by fault-free sensors (it lies in the row space of U C), yet scheduled on the estimate x̂ in the observer and the controller (METHOD.md §4; `measured = true` in the premise reads it from the sensors, §6a)"
    } else {
        "not measured fault-free: estimated (the observer and the controller schedule on x̂, the plant on the true state; METHOD.md §4)"
    };
    let outputs = match &front.rule_c {
        Some(maps) => format!(
            ". The sensors' map depends on the rule (one C_i per rule, {} maps, METHOD.md §3d): the plant reads y = Σ_i μ_i C_i x + D_f f with the true weights, the observer runs in its x̂-form with the estimated ones and is designed for every pair of them, and the certificate covers every pair of true and estimated output maps (§6b); the controller is designed on their mean (§5) and certified on all of them",
            maps.len()
        ),
        None => String::new(),
    };
    format!("{what}: {how}{outputs}")
}

/// Where a `[ts]` case's certificate holds, in words: the region (a sector or linearisation case)
/// or the premises' validity domains.
pub fn domain_words(front: &TsFrontEnd) -> &'static str {
    // a sector or linearisation case is valid on its region's box (which bounds every premise)
    if front.section.sector_summary.is_some() {
        "the region (every state in its box, so every premise in its proven bounds)"
    } else if (front.section.linearization_summary.as_ref()).is_some_and(|l| !l.region.is_empty()) {
        "the premise's validity domain and the model's region"
    } else if !front.section.grid.is_empty() {
        "every premise's validity domain"
    } else {
        "the premise's validity domain"
    }
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    tsmodel::rows::to_rows(m)
}

/// The plant's section of the report: names and units, the premise and how it is read, the
/// rules, what is simulated (and how far the model is from its equations), the matrices.
pub fn sections(front: &TsFrontEnd, design: &DesignFile) -> Vec<Section> {
    let d = design;
    let sec = &front.section;
    let model = &front.model;
    let mut h = Section::new("plant", "Plant ([ts])");
    if !sec.source.is_empty() {
        h.p(format!("Source: {}", sec.source));
    }
    h.list(vec![
        format!("states: {}", sec.states.iter().map(Named::column).collect::<Vec<_>>().join(", ")),
        format!("inputs: {}", sec.inputs.iter().map(Named::column).collect::<Vec<_>>().join(", ")),
        format!("sensors: {}", sec.sensor_names(model.p()).iter().map(Named::column).collect::<Vec<_>>().join(", ")),
        format!("disturbances: {}", sec.disturbance_names(model.nd()).iter().map(Named::column).collect::<Vec<_>>().join(", ")),
        format!("premise: {}", premise_statement(front, d)),
        if sec.grid.is_empty() {
            format!("rules: {}; memberships: {}", model.r(), serde_json::to_string(&sec.memberships).unwrap_or_default())
        } else {
            format!("rules: {} (the grid of {} premises' sets, premise 1 varying fastest); sets per premise: {}", model.r(), sec.grid.len(), serde_json::to_string(&sec.grid.iter().map(|(_, sets)| sets).collect::<Vec<_>>()).unwrap_or_default())
        },
        match (&front.equations, equation_mismatch(front)) {
            (Some(_), Some(m)) => format!("simulated plant: the nonlinear equations of [ts.equations]; {m}"),
            _ => "simulated plant: the T–S model itself (no [ts.equations], or [simulation] plant = \"ts\": the runs test the observer and the law, not the model's error)".to_string(),
        },
    ]);
    let mut text = String::new();
    for (i, (a, b)) in model.a.iter().zip(&model.b).enumerate() {
        text += &format!(
            "A_{} =\n{}\nB_{} =\n{}\n",
            i + 1,
            report::matrix_text(&rows(a)),
            i + 1,
            report::matrix_text(&rows(b))
        );
    }
    match &front.rule_c {
        None => text += &format!("C =\n{}\n", report::matrix_text(&rows(&model.c))),
        Some(maps) => {
            for (i, c) in maps.iter().enumerate() {
                text += &format!("C_{} =\n{}\n", i + 1, report::matrix_text(&rows(c)));
            }
            text += &format!(
                "C (their mean, the reference map of METHOD.md §3d) =\n{}\n",
                report::matrix_text(&rows(&model.c))
            );
        }
    }
    text += &format!(
        "B_d =\n{}\nD_f =\n{}\n",
        report::matrix_text(&rows(&model.bd)),
        report::matrix_text(&rows(&model.df))
    );
    h.pre(text);
    vec![h]
}
