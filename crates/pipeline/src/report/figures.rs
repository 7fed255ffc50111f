//! The figures of a simulation, for every plant alike, named by the paper's (METHOD.md §7, Figs
//! 3–6): the inputs, the faults with their estimates and the control input, the states without
//! and with FTC against the fault-free run, and the estimation errors; and the figure of a
//! replayed campaign run. Angles are drawn in degrees (a column in rad or rad/s).

use crate::simulate::SimOutcome;
use report::{Figure, LineStyle, Panel, Series};
use sim::run::Trace;
use sim::trace::Signals;

/// The factor and the unit a column is drawn in: degrees for rad and rad/s.
fn display(column: &str) -> (f64, String) {
    let unit = column
        .rsplit_once('(')
        .and_then(|(_, u)| u.strip_suffix(')'))
        .unwrap_or("");
    let deg = 180.0 / std::f64::consts::PI;
    match unit {
        "rad" => (deg, "deg".into()),
        "rad/s" => (deg, "deg/s".into()),
        u => (1.0, u.to_string()),
    }
}

/// The name of a column without its unit.
fn bare(column: &str) -> &str {
    column.rsplit_once(" (").map_or(column, |(n, _)| n)
}

fn axis(column: &str) -> String {
    match display(column) {
        (_, u) if u.is_empty() => bare(column).to_string(),
        (_, u) => format!("{} ({u})", bare(column)),
    }
}

fn series(trace: &Trace, col: &str, label: &str, style: LineStyle, scale: f64) -> Series {
    Series {
        label: label.into(),
        x: trace.column("t (s)"),
        y: trace.column(col).iter().map(|v| v * scale).collect(),
        style,
    }
}

fn panel(title: &str, y_label: &str, series: Vec<Series>) -> Panel {
    Panel {
        title: title.into(),
        x_label: "time (s)".into(),
        y_label: y_label.into(),
        series,
        y_range: None,
    }
}

fn fig(name: &str, panels: Vec<Panel>, rows: usize) -> Figure {
    Figure {
        name: name.into(),
        columns: panels.len().clamp(1, 2),
        panels,
        width: 1400,
        height: 450 * rows.max(1) as u32 + 50,
    }
}

/// Figures 3–6 of a simulation; none when a run is missing.
pub fn simulation_figures(out: &SimOutcome) -> Vec<Figure> {
    let (Some(ftc), Some(ftc0), Some(noftc)) = (
        out.trace(crate::law::LoopRun::FTC_FAULTS),
        out.trace(crate::law::LoopRun::FTC_FAULTFREE),
        out.trace(crate::law::LoopRun::NOFTC_FAULTS),
    ) else {
        return Vec::new();
    };
    let sg: &Signals = &out.signals;
    // Fig. 3: what the loop is driven by
    let mut inputs = Vec::new();
    for (k, d) in sg.disturbances.iter().enumerate() {
        let (scale, _) = display(d);
        inputs.push(panel(
            &format!("disturbance {}", bare(d)),
            &axis(d),
            vec![series(ftc, d, bare(d), LineStyle::solid(k), scale)],
        ));
    }
    for (k, d) in sg.known.iter().enumerate() {
        let (scale, _) = display(d);
        inputs.push(panel(
            &format!("{} (the driver's or the operator's)", bare(d)),
            &axis(d),
            vec![series(ftc, d, bare(d), LineStyle::solid(k + 1), scale)],
        ));
    }
    // Fig. 4: the faults with their estimates, and the control input with and without FTC
    let mut faults = Vec::new();
    for (k, (f, fh)) in sg.faults.iter().zip(&sg.fault_estimates).enumerate() {
        faults.push(series(ftc, f, bare(f), LineStyle::solid(2 * k), 1.0));
        faults.push(series(
            ftc,
            fh,
            &format!("{} estimate", bare(f)),
            LineStyle::dashed(2 * k + 1),
            1.0,
        ));
    }
    let mut fig4 = vec![panel(
        "sensor faults and their estimates (FTC run)",
        "fault",
        faults,
    )];
    for u in &sg.inputs {
        let (scale, _) = display(u);
        fig4.push(panel(
            &format!("control input {}", bare(u)),
            &axis(u),
            vec![
                series(ftc, u, "with FTC", LineStyle::solid(0), scale),
                series(noftc, u, "without FTC", LineStyle::dashed(1), scale),
            ],
        ));
    }
    // Fig. 5: each state of the faulty runs against the fault-free FTC run
    let mut states = Vec::new();
    for x in &sg.states {
        let (scale, _) = display(x);
        for (title, run, color) in [("without FTC", noftc, 1), ("with FTC", ftc, 0)] {
            states.push(panel(
                &format!("{} {title}", bare(x)),
                &axis(x),
                vec![
                    series(run, x, "faulty", LineStyle::solid(color), scale),
                    series(ftc0, x, "fault-free", LineStyle::dashed(7), scale),
                ],
            ));
        }
    }
    // Fig. 6: the estimation errors of the FTC run
    let t = ftc.column("t (s)");
    let errors = |pairs: Vec<(String, String)>, scaled: bool| -> Vec<Series> {
        pairs
            .iter()
            .enumerate()
            .map(|(k, (col, est))| {
                let scale = if scaled { display(col).0 } else { 1.0 };
                let (x, xh) = (ftc.column(col), ftc.column(est));
                Series {
                    label: format!("{} est − {}", bare(col), bare(col)),
                    x: t.clone(),
                    y: x.iter().zip(&xh).map(|(a, b)| (b - a) * scale).collect(),
                    style: LineStyle::solid(k),
                }
            })
            .collect()
    };
    let state_errors = errors(
        sg.states
            .iter()
            .map(|x| (x.clone(), Signals::estimate(x)))
            .collect(),
        true,
    );
    let fault_errors = errors(
        sg.faults
            .iter()
            .cloned()
            .zip(sg.fault_estimates.iter().cloned())
            .collect(),
        false,
    );
    let n_inputs = inputs.len();
    let n_fig4 = fig4.len();
    vec![
        fig("fig3-inputs", inputs, n_inputs.div_ceil(2)),
        fig("fig4-faults-control", fig4, n_fig4.div_ceil(2)),
        fig("fig5-states", states, sg.states.len()),
        fig(
            "fig6-errors",
            vec![
                panel(
                    "state estimation errors (FTC run; angles in deg)",
                    "error",
                    state_errors,
                ),
                panel(
                    "fault estimation errors (FTC run)",
                    "f est − f",
                    fault_errors,
                ),
            ],
            1,
        ),
    ]
}

/// The figure of a replayed campaign run: each state and the first control input over time,
/// one curve per loop (the fault-free FTC loop dashed: it often lies on the faulty one).
pub fn replay_figure(traces: &[(String, Trace)], signals: &Signals) -> Figure {
    let columns: Vec<&String> = signals
        .states
        .iter()
        .chain(signals.inputs.first())
        .collect();
    let panels: Vec<Panel> = columns
        .iter()
        .map(|col| {
            let (scale, _) = display(col);
            panel(
                bare(col),
                &axis(col),
                traces
                    .iter()
                    .enumerate()
                    .filter(|(_, (_, t))| t.col(col).is_some())
                    .map(|(k, (name, t))| {
                        let style = if name == "ftc_faultfree" {
                            LineStyle::dashed(k)
                        } else {
                            LineStyle::solid(k)
                        };
                        series(t, col, name, style, scale)
                    })
                    .collect(),
            )
        })
        .collect();
    let cols = panels.len().clamp(1, 3);
    Figure {
        name: "replay".into(),
        columns: cols,
        width: 600 * cols as u32,
        height: 450 * panels.len().div_ceil(3).max(1) as u32,
        panels,
    }
}
