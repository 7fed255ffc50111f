//! The vehicle's sections of the report: the case's car and tyres, the tyre fit and the T–S
//! model, and what the paper got wrong.

use super::Vehicle;
use crate::case::Case;
use crate::label::Label;
use report::Section;

/// The errata of the paper that the tool corrects (METHOD.md), in our words.
pub fn errata() -> Vec<String> {
    [
        "Eq. (1) lacks the −r term of the sideslip dynamics, (8) writes ṙ where r belongs, and the disturbance matrix is printed as [0; 1; −J] instead of [0; 1/J] (here [0; 1000/J] for d in kN·m).",
        "The membership function (7) is garbled in print; it is read as the generalised bell 1/(1 + |(x − c)/a|^(2b)) of |α_f|.",
        "The printed S_1, S_2 do not match Table 1, and Table 1's low-stiffness vertex is unstable (eigenvalue ≈ +0.70).",
        "Theorem 1's LMI (17)–(18) is garbled (K_ij mixes B and A); the corrected form keeps ΔA_ij, ΔB_ij and B_d as separate channels and holds for all pairs (i, j), because μ(ξ) and μ(ξ̂) have different premises.",
        "The closed loop (33) drops the term B_i K_k ℓ e, writes ḋ for d and merges the observer index with the controller index; the sound loop is a triple sum over plant, observer and controller rules.",
        "The rule relaxation (36) is applied to products μ_i(ξ) μ_j(ξ̂) of different premises, where it is invalid; here it is used only on the estimated-premise loop A_j + B_j K_k C.",
        "The Young-inequality route (A.6) replaces the stabilising feedback term by a positive bound, so it certifies only tiny gains around a stable plant; the controller here is designed by Crusius–Trofino and the loop certified separately.",
        "The fuzzy Lyapunov function (A.1) needs bounds on the membership derivatives, which the paper does not impose; a common quadratic Lyapunov matrix is used instead.",
        "With one fault per sensor (s = p), the paper's observer never uses the sensors for the state: its estimate is an open-loop simulation and the FTC input is identical with and without faults.",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

/// The paper's errata as the report's closing section.
pub fn errata_section() -> Section {
    let mut s = Section::new(
        "errata",
        "What the paper got wrong, and what the tool does instead",
    );
    s.list(errata());
    s
}

/// The case's car and the tyre fit.
pub fn sections(case: &Case, vehicle: &Vehicle) -> Vec<Section> {
    let mut sec = Section::new("case", "Case");
    let v = &case.vehicle;
    sec.table(
        &["parameter", "value"],
        vec![
            vec!["mass m (kg)".into(), format!("{}", v.mass)],
            vec!["yaw inertia J (kg·m²)".into(), format!("{}", v.yaw_inertia)],
            vec!["a_f, a_r (m)".into(), format!("{}, {}", v.a_f, v.a_r)],
            vec!["speed U (m/s)".into(), format!("{}", v.speed)],
            vec![
                "C_f10, C_r10 (N/rad)".into(),
                format!("{}, {}", v.c_f10, v.c_r10),
            ],
            vec![
                "Table 1 C_f20, C_r20 (N/rad)".into(),
                format!("{}, {}", v.c_f20, v.c_r20),
            ],
            vec![
                "μ_peak, C, E".into(),
                format!(
                    "{}, {}, {}",
                    case.tyre.mu_peak, case.tyre.shape_c, case.tyre.curvature_e
                ),
            ],
            vec!["sensors".into(), case.model.sensors.label()],
            vec![
                "stiffness deviation d_i".into(),
                format!("{:?}", case.fit.stiffness_deviation),
            ],
        ],
    );

    let mut fit = Section::new("fit", "Tyre fit and T–S model");
    let f = &vehicle.fit.report;
    fit.p(format!(
        "Generalised-bell memberships of |α| and per-rule stiffnesses fitted by Levenberg–Marquardt with least-squares stiffnesses ({} starts, best #{}). RMS error {:.1} N front, {:.1} N rear; max {:.1} / {:.1} N; peak force {:.0} / {:.0} N.",
        f.starts.len(),
        f.best_start,
        f.rms_error_n.front,
        f.rms_error_n.rear,
        f.max_error_n.front,
        f.max_error_n.rear,
        f.peak_force_n.front,
        f.peak_force_n.rear
    ));
    let mut rows = Vec::new();
    for (i, b) in f.memberships.iter().enumerate() {
        rows.push(vec![
            format!("rule {}", i + 1),
            format!("{:.4}", b.a),
            format!("{:.4}", b.b),
            format!("{:.4}", b.c),
            format!("{:.0}", f.stiffness.front[i]),
            format!("{:.0}", f.stiffness.rear[i]),
            crate::design::eig_list(&f.fitted.vertex_eigenvalues[i]),
            crate::design::eig_list(&f.table1.vertex_eigenvalues[i]),
        ]);
    }
    fit.table(
        &[
            "rule",
            "a (rad)",
            "b",
            "c (rad)",
            "C_f (N/rad)",
            "C_r (N/rad)",
            "eig A_i (fitted)",
            "eig A_i (Table 1)",
        ],
        rows,
    );
    fit.list(f.findings.clone());
    fit.figure(
        "tyre-fit",
        "Tyre force per tyre against slip (magic formula, T–S fit, linear limit) and the memberships.",
    );
    vec![sec, fit]
}
