//! The sweep's results for people and files: sweep.csv, counts.json, the feasibility map and the
//! printed summary.

use super::*;

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// sweep.csv: one row per point and condition.
pub fn csv(r: &SweepResult) -> String {
    let mut out = String::new();
    for p in &r.params {
        out.push_str(&csv_field(&p.name));
        out.push(',');
    }
    out.push_str("condition,feasible,verified,solve_s,iterations,status,detail\n");
    for row in &r.rows {
        for v in &row.values {
            out.push_str(&format!("{v},"));
        }
        out.push_str(&format!(
            "{},{},{},{:.6},{},{},{}\n",
            csv_field(&row.condition),
            row.feasible,
            row.verified,
            row.seconds,
            row.iterations.map(|i| i.to_string()).unwrap_or_default(),
            row.status,
            csv_field(&row.detail)
        ));
    }
    out
}

/// The feasibility-region map: one panel per condition over the first two parameters, dots
/// for verified points and crosses for the others.
pub fn figure(r: &SweepResult) -> report::Figure {
    use report::{Figure, LineStyle, Panel, Series};
    let nc = r.counts.len();
    let (xl, yl) = (
        r.params[0].name.clone(),
        r.params
            .get(1)
            .map(|p| p.name.clone())
            .unwrap_or_else(|| "-".into()),
    );
    let extra = if r.params.len() > 2 {
        " (all values of the other parameters overlaid)"
    } else {
        ""
    };
    let panels: Vec<Panel> = r
        .counts
        .iter()
        .enumerate()
        .map(|(ci, c)| {
            let (mut vx, mut vy, mut ox, mut oy) = (vec![], vec![], vec![], vec![]);
            for row in r.rows.iter().skip(ci).step_by(nc) {
                let (x, y) = (row.values[0], row.values.get(1).copied().unwrap_or(0.0));
                if row.verified {
                    vx.push(x);
                    vy.push(y);
                } else {
                    ox.push(x);
                    oy.push(y);
                }
            }
            Panel {
                title: format!(
                    "{}: {} of {} verified{extra}",
                    c.condition, c.verified, c.points
                ),
                x_label: xl.clone(),
                y_label: yl.clone(),
                series: vec![
                    Series {
                        label: "verified".into(),
                        x: vx,
                        y: vy,
                        style: LineStyle::markers(2),
                    },
                    Series {
                        label: "not verified".into(),
                        x: ox,
                        y: oy,
                        style: LineStyle::crosses(1),
                    },
                ],
                y_range: None,
            }
        })
        .collect();
    let columns = nc.clamp(1, 3);
    let rows = nc.div_ceil(columns).max(1);
    Figure {
        name: "feasibility-map".into(),
        panels,
        columns,
        width: 520 * columns as u32,
        height: 480 * rows as u32,
    }
}

/// counts.json: the grid, the options, the per-condition counts and the timing.
///
/// # Errors
/// As [`crate::json_float::to_json`].
pub fn counts_json(r: &SweepResult) -> Result<String, Error> {
    crate::json_float::to_json(r)
}

/// The printed summary: one line per condition and the total time.
pub fn summary(r: &SweepResult) -> String {
    let grid: Vec<String> = r
        .params
        .iter()
        .map(|p| {
            format!(
                "{} = {}:{}:{} ({})",
                p.name, p.start, p.step, p.stop, p.count
            )
        })
        .collect();
    let points = r.counts.first().map(|c| c.points).unwrap_or(0);
    let mut out = format!(
        "sweep of {} over {} — {points} points\n",
        r.template,
        grid.join(", ")
    );
    for c in &r.counts {
        out.push_str(&format!(
            "{:<28} {:>6} verified  {:>6} infeasible  {:>4} numerical failures  {:>4} unverified  {:>8.2} s solving\n",
            c.condition, c.verified, c.infeasible, c.numerical_failure, c.unverified, c.solve_seconds
        ));
    }
    out.push_str(&format!(
        "total {:.2} s on {} threads\n",
        r.seconds, r.threads
    ));
    out
}
