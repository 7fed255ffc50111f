//! The readable summary of a design (what `tsftc design` prints), and its one-line pieces the
//! report reuses.

use super::DesignFile;
use crate::label::Label;
use synth::certificate::Certificate;
use synth::observer::ObserverDesign;

/// Eigenvalues `re±im i`, three decimals.
pub fn eig_list(ev: &[[f64; 2]]) -> String {
    ev.iter()
        .map(|z| {
            if z[1].abs() < 1e-12 {
                format!("{:.3}", z[0])
            } else {
                format!("{:.3}{:+.3}i", z[0], z[1])
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

fn cert_line(name: &str, c: &Certificate) -> String {
    let verdict = if c.verified {
        "verified on the T–S model"
    } else {
        "NOT verified"
    };
    format!(
        "  {name}: η = {:.4}, {} vertices, worst re-evaluated eigenvalue {:.3e}, min eig P {:.3e}, solver {} — {verdict}\n",
        c.eta, c.vertices, c.worst_eigenvalue, c.min_eig_p, c.lmi.solve_text()
    )
}

/// One line on the observer: structure, γ, λ, E, LMI statistics and the worst re-checked eigenvalue.
pub fn observer_line(o: &ObserverDesign) -> String {
    format!(
        "{}, {}: γ = {:.4}, λ = {:.4}, det E = {:.3e}, cond E = {:.1}; {} LMIs, solver {}, worst re-evaluated eigenvalue {:.2e}",
        o.structure.label(),
        o.variant.label(),
        o.gamma,
        o.lambda,
        o.det_e,
        o.cond_e,
        o.lmi.lmis,
        o.lmi.solve_text(),
        o.lmi.worst_eigenvalue.unwrap_or(f64::NAN)
    )
}

/// The readable summary.
pub fn summary(d: &DesignFile) -> String {
    let mut s = format!("design ({})\n", d.case);
    s += "structure:\n";
    for line in &d.structure.statements {
        s += &format!("  * {line}\n");
    }
    let o = &d.observer;
    s += &format!("observer: {}\n", observer_line(o));
    for (j, ev) in o.error_eigenvalues.iter().enumerate() {
        s += &format!("  eig(T M_{}) = [{}]\n", j + 1, eig_list(ev));
    }
    if let Some(p) = &o.paper {
        s += &format!(
            "  §3a identity eig(E⁻¹S_j) = eig(A_j) ∪ eig(−W): max error {:.2e}\n",
            p.eigenvalue_identity_error
        );
    }
    let c = &d.controller;
    if let Some(perf) = &d.performance {
        s += &format!(
            "performance (METHOD.md §9): γ = {:.4} over {} scenarios, grid re-check {:.2e}, sampled gain {:.4} ≤ γ\n",
            perf.gamma, perf.scenarios, perf.worst_bounded_real, perf.peak_gain_sampled
        );
    }
    s += &format!(
        "controller ({}, α = {:.3}): {} LMIs, {}\n",
        c.relaxation.label(),
        c.alpha,
        c.lmi.lmis,
        c.lmi.solve_text()
    );
    // row by row (`; ` between rows): a gain with several inputs is not a flat list
    for (k, kk) in c.k.iter().enumerate() {
        let rows: Vec<String> = kk
            .row_iter()
            .map(|row| {
                row.iter()
                    .map(|v| format!("{}", (v * 1e4).round() / 1e4))
                    .collect::<Vec<_>>()
                    .join(", ")
            })
            .collect();
        s += &format!("  K_{} = [{}]\n", k + 1, rows.join("; "));
    }
    s += if d.measured_premise.is_some() {
        "certificate (common P over every (plant vertex, its own observer rule: the premise is measured, §6a; controller rule)):\n"
    } else {
        "certificate (common P over every (plant vertex, observer rule, controller rule)):\n"
    };
    s += &cert_line("FTC   ", &d.certificate.ftc);
    s += &cert_line("no FTC", &d.certificate.no_ftc);
    if let Some(b) = &d.certified_budget {
        let a = &b.amplitude;
        s += &if a.verified {
            format!(
                "budget (METHOD.md §8b): certified for |δ_d| ≤ {:.4} rad and |d| ≤ {:.4} {} together ({:.1} % of the nominal inputs), binding: {}\n",
                b.steer_rad,
                b.disturbance,
                b.disturbance_unit,
                100.0 * b.scale_of_nominal,
                a.binding_row.as_deref().unwrap_or("none")
            )
        } else {
            format!(
                "budget (METHOD.md §8b): none certified ({})\n",
                a.reason
                    .as_deref()
                    .unwrap_or("no scale passed the re-check")
            )
        };
    }
    s += &format!(
        "timings: fit {:.2} s, observer {:.3} s, controller {:.3} s, certificates {:.3} s, budget {:.2} s\n",
        d.timings.fit_s,
        d.timings.observer_s,
        d.timings.controller_s,
        d.timings.certificate_s,
        d.timings.budget_s
    );
    s
}
