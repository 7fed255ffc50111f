//! The one module that writes files. Commands write into `./tsftc-out/<case-name>/` by default,
//! `--out DIR` directly; every file is written atomically (temporary file, then rename), and a
//! directory is only ever written into or replaced when tsftc wrote it ([`report::MARKER`]).

use crate::campaign::{self, Replay, ShardFile};
use crate::case::Case;
use crate::design::DesignFile;
use crate::law::Designed;
use crate::run::RunReport;
use crate::simulate::SimOutcome;
use crate::Error;
use report::{Figure, Overwrite};
use sim::run::Trace;
use std::path::{Path, PathBuf};

pub use crate::json_float::to_json;

/// The output directory, created and marked as tsftc's if needed; an existing directory that
/// tsftc did not write (or a file) is refused unless `overwrite` allows it. Without `out` it is
/// `./tsftc-out/<default>`; the directories tsftc creates on the way there (a case's
/// `tsftc-out/<case>/` above its `campaign/`) are marked as tsftc's too, so a later `tsftc run`
/// of the case may replace them.
///
/// # Errors
/// [`Error::Output`] for a path that is not tsftc's; [`Error::Input`] when it cannot be
/// created.
pub fn out_dir(
    out: Option<PathBuf>,
    default: &str,
    overwrite: Overwrite,
) -> Result<PathBuf, Error> {
    let cannot = |dir: &Path, e: report::ReportError| match e {
        report::ReportError::NotOurs { .. } => Error::Output(e),
        e => Error::Input(format!(
            "{}: cannot create output directory: {e}",
            dir.display()
        )),
    };
    let dir = match out {
        Some(dir) => dir,
        None => {
            let root = Path::new("tsftc-out");
            let dir = root.join(default);
            // mark the directories created between tsftc-out/ and the output as tsftc's
            let mut between = dir.parent();
            let mut created = Vec::new();
            while let Some(p) = between.filter(|p| *p != root && !p.as_os_str().is_empty()) {
                if !p.exists() {
                    created.push(p.to_path_buf());
                }
                between = p.parent();
            }
            for p in created.iter().rev() {
                report::prepare_dir(p, Overwrite::OwnOnly).map_err(|e| cannot(p, e))?;
            }
            dir
        }
    };
    report::prepare_dir(&dir, overwrite).map_err(|e| cannot(&dir, e))?;
    Ok(dir)
}

/// Writes one file atomically.
///
/// # Errors
/// [`Error::Failed`] on a file-system failure, naming the file.
pub fn write(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    report::write_atomic(path, bytes).map_err(|e| Error::Failed(e.to_string()))
}

/// Writes `<name>.png` and `<name>.svg` into `dir`.
///
/// # Errors
/// [`Error::Failed`] when rendering or writing fails.
pub fn figure(fig: &Figure, dir: &Path) -> Result<(), Error> {
    let fail = |e: report::ReportError| Error::Failed(e.to_string());
    report::render_png_atomic(fig, &dir.join(format!("{}.png", fig.name))).map_err(fail)?;
    let svg = report::render_svg(fig).map_err(fail)?;
    write(&dir.join(format!("{}.svg", fig.name)), svg.as_bytes())
}

fn write_traces(dir: &Path, traces: &[(String, Trace)]) -> Result<(), Error> {
    std::fs::create_dir_all(dir).map_err(|e| Error::Failed(format!("{}: {e}", dir.display())))?;
    for (name, trace) in traces {
        write(&dir.join(format!("{name}.csv")), trace.to_csv().as_bytes())?;
    }
    Ok(())
}

/// `tsftc fit`: fit.json and the tyre figure; returns fit.json's text.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_fit(dir: &Path, fit: &crate::plant::vehicle::FitOutcome) -> Result<String, Error> {
    let text = to_json(&fit.report)?;
    write(&dir.join("fit.json"), text.as_bytes())?;
    figure(&crate::plant::vehicle::fit::tyre_figure(fit), dir)?;
    Ok(text)
}

/// `tsftc design`: design.json (and the vehicle's fit.json and tyre figure); returns
/// design.json's text.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_design(dir: &Path, designed: &Designed) -> Result<String, Error> {
    if let Some(v) = designed.plant.as_vehicle() {
        write_fit(dir, &v.fit)?;
    }
    write_design_file(dir, &designed.design)
}

fn write_design_file(dir: &Path, design: &DesignFile) -> Result<String, Error> {
    let text = to_json(design)?;
    write(&dir.join("design.json"), text.as_bytes())?;
    Ok(text)
}

/// `tsftc simulate`: `traces/<run>.csv`, the simulation's figures (and the bank's timeline) and
/// metrics.json; returns metrics.json's text.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_simulation(
    dir: &Path,
    case: &Case,
    designed: &Designed,
    outcome: &SimOutcome,
) -> Result<String, Error> {
    write_traces(&dir.join("traces"), &outcome.traces)?;
    for fig in crate::report::simulation_figures(outcome) {
        figure(&fig, dir)?;
    }
    if let (Some(bank), Some(trace)) = (
        &designed.design.bank,
        outcome.trace(crate::law::LoopRun::FTC_FAULTS),
    ) {
        figure(
            &crate::law::bank::report::timeline_figure("bank-timeline", trace, bank),
            dir,
        )?;
    }
    let text = to_json(&crate::simulate::metrics_file(case, outcome))?;
    write(&dir.join("metrics.json"), text.as_bytes())?;
    Ok(text)
}

/// `tsftc simulate --replay I`: each loop's trace as CSV, their figure (`replay.png`/`.svg`:
/// the states and the input of every loop) and replay.json (the record, with its sampled
/// parameters also by name under `parameters`); returns its text.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_replay(
    dir: &Path,
    r: &Replay,
    signals: &sim::trace::Signals,
) -> Result<String, Error> {
    for (name, trace) in &r.traces {
        write(&dir.join(format!("{name}.csv")), trace.to_csv().as_bytes())?;
    }
    figure(&crate::report::replay_figure(&r.traces, signals), dir)?;
    let mut value = serde_json::to_value(r)
        .map_err(|e| Error::Failed(format!("cannot serialise the result: {e}")))?;
    let named: serde_json::Map<String, serde_json::Value> = r
        .param_names
        .iter()
        .zip(&r.record.params)
        .map(|(name, v)| (name.clone(), serde_json::json!(v)))
        .collect();
    value["parameters"] = serde_json::Value::Object(named);
    let text = to_json(&value)?;
    write(&dir.join("replay.json"), text.as_bytes())?;
    Ok(text)
}

/// A campaign: runs.csv, summary.json, campaign.json and its figures.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_campaign(dir: &Path, f: &ShardFile) -> Result<(), Error> {
    write(&dir.join("runs.csv"), campaign::runs_csv(f).as_bytes())?;
    write(
        &dir.join("summary.json"),
        to_json(&campaign::summary(f))?.as_bytes(),
    )?;
    write(&dir.join("campaign.json"), to_json(f)?.as_bytes())?;
    for fig in campaign::figures(f) {
        figure(&fig, dir)?;
    }
    Ok(())
}

/// One shard of a campaign as `shard-K-of-M.json`; returns its path.
///
/// # Errors
/// As [`write()`].
pub fn write_shard(dir: &Path, f: &ShardFile) -> Result<PathBuf, Error> {
    let path = dir.join(format!("shard-{}-of-{}.json", f.shard[0], f.shard[1]));
    write(&path, to_json(f)?.as_bytes())?;
    Ok(path)
}

/// `tsftc run`: everything into `target`, staged beside it and renamed into place, so a failure
/// leaves the previous output as it was. `target` must be tsftc's (or absent, or empty) unless
/// `overwrite` is [`Overwrite::Force`]; a regular file is never replaced.
///
/// # Errors
/// [`Error::Output`] for a target that is not tsftc's; as [`write()`] and [`figure`].
pub fn write_run(target: &Path, overwrite: Overwrite, r: &RunReport) -> Result<(), Error> {
    let p = &r.pipeline;
    report::replace_dir_atomically::<Error>(target, overwrite, |dir| {
        for fig in &r.figures {
            figure(fig, dir)?;
        }
        write(&dir.join("report.html"), r.html.as_bytes())?;
        write(&dir.join("summary.json"), to_json(&r.summary)?.as_bytes())?;
        if let Some(v) = p.designed.plant.as_vehicle() {
            write(&dir.join("fit.json"), to_json(&v.fit.report)?.as_bytes())?;
        }
        write_design_file(dir, &p.designed.design)?;
        write_traces(&dir.join("traces"), &p.sim.traces)?;
        if let Some(c) = &p.campaign {
            write(
                &dir.join("campaign-runs.csv"),
                campaign::runs_csv(&c.result).as_bytes(),
            )?;
        }
        Ok(())
    })
}

/// `tsftc sweep`: sweep.csv, counts.json and the map (PNG and SVG) into `dir` (prepared by
/// [`out_dir`]), each file atomically.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_sweep(dir: &Path, r: &crate::matrices::sweep::SweepResult) -> Result<(), Error> {
    use crate::matrices::sweep;
    write(&dir.join("sweep.csv"), sweep::csv(r).as_bytes())?;
    write(&dir.join("counts.json"), sweep::counts_json(r)?.as_bytes())?;
    figure(&sweep::figure(r), dir)
}

/// Writes a text file (a case, the schema) to `path`, which must not exist: a user's file is
/// never overwritten.
///
/// # Errors
/// [`Error::Input`] when `path` exists, saying how to write elsewhere; as [`write()`].
pub fn write_new_file(path: &Path, text: &str) -> Result<(), Error> {
    if path.exists() {
        return Err(Error::Input(format!(
            "{}: already exists; not overwritten (remove it, or write elsewhere with --to PATH)",
            path.display()
        )));
    }
    // a missing directory is the user's input, named as such (not a temporary file's error)
    let parent = path.parent().filter(|d| !d.as_os_str().is_empty());
    if let Some(dir) = parent.filter(|d| !d.is_dir()) {
        return Err(Error::Input(format!(
            "{}: the directory {} does not exist (create it first)",
            path.display(),
            dir.display()
        )));
    }
    write(path, text.as_bytes())
}
