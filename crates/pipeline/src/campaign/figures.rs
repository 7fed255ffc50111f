//! The campaign's figures: per criterion the distribution of its metric for each loop it judges
//! (the limit marked; values beyond the plotted range counted in the last bin, so the region
//! that passes stays readable), and pass/fail over the first two sampled parameters for each loop.

use super::record::{RunRecord, ShardFile};
use crate::law::LoopRun;
use report::{Figure, LineStyle, Panel, Series};

/// Step outline of a histogram of `values` on `[0, hi]` with `bins` bins.
fn histogram(values: &[f64], hi: f64, bins: usize, label: &str, style: LineStyle) -> Series {
    let width = hi / bins as f64;
    let mut counts = vec![0usize; bins];
    for &v in values.iter().filter(|v| v.is_finite()) {
        counts[((v / width) as usize).min(bins - 1)] += 1;
    }
    let (mut x, mut y) = (vec![0.0], vec![0.0]);
    for (k, &c) in counts.iter().enumerate() {
        x.extend([k as f64 * width, (k + 1) as f64 * width]);
        y.extend([c as f64, c as f64]);
    }
    x.push(hi);
    y.push(0.0);
    Series {
        label: label.into(),
        x,
        y,
        style,
    }
}

/// The plotted range of a metric: up to three times its limit (the passing region and what
/// lies just beyond it), or the largest finite value when it has no limit or every value is
/// below the limit's range.
fn range_of(values: &[f64], limit: Option<f64>) -> f64 {
    let top = values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max)
        .max(1e-12)
        * 1.0001;
    match limit {
        Some(l) if l > 0.0 => top.min(3.0 * l).max(1.2 * l),
        _ => top,
    }
}

/// Histograms per criterion and the pass map per loop.
pub fn figures(f: &ShardFile) -> Vec<Figure> {
    let loops: Vec<LoopRun> = f
        .settings
        .loops
        .iter()
        .filter_map(|n| LoopRun::from_name(n))
        .collect();
    let style = |k: usize| {
        if k == 0 {
            LineStyle::solid(0)
        } else {
            LineStyle::dashed(k)
        }
    };
    let panels: Vec<Panel> = f
        .settings
        .criteria
        .iter()
        .map(|c| {
            let shown: Vec<LoopRun> = loops
                .iter()
                .copied()
                .filter(|l| l.judged(c.needs) && *l != LoopRun::FTC_FAULTFREE)
                .collect();
            let values: Vec<Vec<f64>> = shown
                .iter()
                .map(|&l| f.records.iter().map(|r| r.metric(l, &c.metric)).collect())
                .collect();
            let hi = range_of(&values.concat(), c.limit);
            let mut series: Vec<Series> = shown
                .iter()
                .zip(&values)
                .enumerate()
                .map(|(k, (l, v))| histogram(v, hi, 30, l.words(), style(k)))
                .collect();
            if let Some(limit) = c.limit.filter(|l| *l > 0.0 && *l <= hi) {
                let top = series
                    .iter()
                    .flat_map(|s| s.y.iter().copied())
                    .fold(1.0, f64::max);
                series.push(Series {
                    label: format!("limit {}", c.key),
                    x: vec![limit, limit],
                    y: vec![0.0, top],
                    style: LineStyle::dashed(3),
                });
            }
            Panel {
                title: format!("{} over {} runs", c.metric, f.records.len()),
                x_label: format!("{} ({}; beyond the range: last bin)", c.metric, c.unit),
                y_label: "runs".into(),
                series,
                y_range: None,
            }
        })
        .collect();
    let names = &f.settings.param_names;
    let scatter = |law: LoopRun| {
        let (pass, fail): (Vec<&RunRecord>, Vec<&RunRecord>) =
            f.records.iter().partition(|r| r.passed(law));
        let pts = |v: &[&RunRecord], label: &str, color: usize| Series {
            label: label.into(),
            x: v.iter()
                .map(|r| r.params.first().copied().unwrap_or(f64::NAN))
                .collect(),
            y: v.iter()
                .map(|r| r.params.get(1).copied().unwrap_or(f64::NAN))
                .collect(),
            // smaller dots as the campaign grows, so 10 000 runs do not paint the panel solid
            style: LineStyle {
                width: match f.records.len() {
                    0..=1000 => 3,
                    1001..=4000 => 2,
                    _ => 1,
                },
                ..LineStyle::markers(color)
            },
        };
        let rate = 100.0 * pass.len() as f64 / f.records.len().max(1) as f64;
        Panel {
            title: format!("pass / fail: {} ({rate:.1} % pass)", law.words()),
            x_label: names.first().cloned().unwrap_or_default(),
            y_label: names.get(1).cloned().unwrap_or_default(),
            series: vec![pts(&pass, "pass", 2), pts(&fail, "fail", 1)],
            y_range: None,
        }
    };
    let rows = panels.len().div_ceil(2).max(1) as u32;
    vec![
        Figure {
            name: "campaign-histograms".into(),
            panels,
            columns: 2,
            width: 1400,
            height: 400 * rows,
        },
        Figure {
            name: "campaign-pass-map".into(),
            panels: loops.iter().map(|&l| scatter(l)).collect(),
            columns: 2,
            width: 1400,
            height: 900,
        },
    ]
}
