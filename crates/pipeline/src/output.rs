//! The one module that writes files. Commands write into `./tsftc-out/<case-name>/` by default,
//! `--out DIR` directly; every file is written atomically (temporary file, then rename), and a
//! directory is only ever written into or replaced when tsftc wrote it ([`report::MARKER`]).

use crate::campaign::{self, ShardFile};
use crate::case::Case;
use crate::design::DesignOutcome;
use crate::fit::{tyre_figure, FitOutcome};
use crate::run::RunReport;
use crate::simulate::{self, SimOutcome};
use crate::ts_case::{
    self, TsCampaignResult, TsDesignOutcome, TsReplay, TsRunReport, TsSimOutcome,
};
use crate::Error;
use report::{Figure, Overwrite};
use serde::Serialize;
use sim::run::Trace;
use std::path::{Path, PathBuf};

/// The output directory, created and marked as tsftc's if needed; an existing directory that
/// tsftc did not write (or a file) is refused unless `overwrite` allows it.
///
/// # Errors
/// [`Error::Output`] for a path that is not tsftc's; [`Error::Input`] when it cannot be
/// created.
pub fn out_dir(
    out: Option<PathBuf>,
    case_name: &str,
    overwrite: Overwrite,
) -> Result<PathBuf, Error> {
    let dir = out.unwrap_or_else(|| Path::new("tsftc-out").join(case_name));
    report::prepare_dir(&dir, overwrite).map_err(|e| match e {
        report::ReportError::NotOurs { .. } => Error::Output(e),
        e => Error::Input(format!(
            "{}: cannot create output directory: {e}",
            dir.display()
        )),
    })?;
    Ok(dir)
}

/// Pretty JSON of any record the pipeline writes.
///
/// # Errors
/// [`Error::Failed`] when serialisation fails (a non-string map key, say).
pub fn to_json<T: Serialize>(v: &T) -> Result<String, Error> {
    serde_json::to_string_pretty(v)
        .map_err(|e| Error::Failed(format!("cannot serialise the result: {e}")))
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
pub fn write_fit(dir: &Path, fit: &FitOutcome) -> Result<String, Error> {
    let text = to_json(&fit.report)?;
    write(&dir.join("fit.json"), text.as_bytes())?;
    figure(&tyre_figure(fit), dir)?;
    Ok(text)
}

/// `tsftc design`: fit.json, the tyre figure and design.json; returns design.json's text.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_design(dir: &Path, outcome: &DesignOutcome) -> Result<String, Error> {
    write_fit(dir, &outcome.fit)?;
    let text = to_json(&outcome.design)?;
    write(&dir.join("design.json"), text.as_bytes())?;
    Ok(text)
}

/// `tsftc simulate`: `traces/<run>.csv`, Figs 3–6 and metrics.json; returns metrics.json's text.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_simulation(
    dir: &Path,
    case: &Case,
    fit: &FitOutcome,
    outcome: &SimOutcome,
) -> Result<String, Error> {
    write_traces(&dir.join("traces"), &outcome.traces)?;
    for fig in simulate::figures(outcome, fit.ts.fitted.s()) {
        figure(&fig, dir)?;
    }
    let text = to_json(&simulate::metrics_file(case, outcome))?;
    write(&dir.join("metrics.json"), text.as_bytes())?;
    Ok(text)
}

/// `tsftc simulate --replay I`: the run's traces as CSV, their figure (`replay.png`/`.svg`: β, r
/// and u of every loop) and replay.json (the record, with its sampled parameters also by name
/// under `parameters`); returns its text.
///
/// # Errors
/// As [`write()`].
pub fn write_replay(
    dir: &Path,
    record: &campaign::RunRecord,
    traces: &[(String, Trace)],
) -> Result<String, Error> {
    for (name, trace) in traces {
        write(&dir.join(format!("{name}.csv")), trace.to_csv().as_bytes())?;
    }
    figure(&simulate::replay_figure(traces), dir)?;
    // the sampled parameters by name beside the record's positional list
    let mut value = serde_json::to_value(record)
        .map_err(|e| Error::Failed(format!("cannot serialise the result: {e}")))?;
    let named: serde_json::Map<String, serde_json::Value> = campaign::PARAM_NAMES
        .iter()
        .zip(&record.params)
        .map(|(name, v)| (name.to_string(), serde_json::json!(v)))
        .collect();
    value["parameters"] = serde_json::Value::Object(named);
    let text = to_json(&value)?;
    write(&dir.join("replay.json"), text.as_bytes())?;
    Ok(text)
}

/// A replayed `[ts]` campaign run: one CSV per law, the states figure and replay.json (the
/// record, the seed, the case).
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_ts_replay(
    dir: &Path,
    r: &TsReplay,
    section: &crate::case::ts::TsSection,
) -> Result<String, Error> {
    for (name, trace) in &r.traces {
        write(&dir.join(format!("{name}.csv")), trace.to_csv().as_bytes())?;
    }
    figure(&ts_case::replay_figure(r, section), dir)?;
    let text = to_json(r)?;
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

/// A campaign of a `[bank]` case (issue 14): runs.csv (sampled parameters, FTC metrics and the
/// diagnosis per run), summary.json (`diagnosis.*`) and campaign.json (the bank and every
/// record).
///
/// # Errors
/// As [`write()`].
pub fn write_esc_campaign(dir: &Path, c: &crate::esc::EscCampaign) -> Result<(), Error> {
    write(&dir.join("runs.csv"), crate::esc::runs_csv(c).as_bytes())?;
    write(
        &dir.join("summary.json"),
        to_json(&crate::esc::summary(c))?.as_bytes(),
    )?;
    write(&dir.join("campaign.json"), to_json(c)?.as_bytes())?;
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

/// One shard of a `[ts]` campaign as `shard-K-of-M.json`; returns its path.
///
/// # Errors
/// As [`write()`].
pub fn write_ts_shard(dir: &Path, c: &TsCampaignResult) -> Result<PathBuf, Error> {
    let path = dir.join(format!("shard-{}-of-{}.json", c.shard[0], c.shard[1]));
    write(&path, to_json(c)?.as_bytes())?;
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
        write(&dir.join("fit.json"), to_json(&p.fit.report)?.as_bytes())?;
        write(&dir.join("design.json"), to_json(&p.design)?.as_bytes())?;
        write_traces(&dir.join("traces"), &p.sim.traces)?;
        if let Some((c, _)) = &p.campaign {
            write(
                &dir.join("campaign-runs.csv"),
                campaign::runs_csv(c).as_bytes(),
            )?;
        }
        Ok(())
    })
}

/// `tsftc design` on a `[ts]` case: design.json; returns its text.
///
/// # Errors
/// As [`write()`].
pub fn write_ts_design(dir: &Path, outcome: &TsDesignOutcome) -> Result<String, Error> {
    let text = to_json(&outcome.design)?;
    write(&dir.join("design.json"), text.as_bytes())?;
    Ok(text)
}

/// `tsftc simulate` on a `[ts]` case: `traces/<run>.csv`, the figures (`states`, `faults`,
/// `inputs`) and metrics.json; returns metrics.json's text.
///
/// # Errors
/// As [`write()`] and [`figure`].
pub fn write_ts_simulation(
    dir: &Path,
    case: &Case,
    outcome: &TsSimOutcome,
    section: &crate::case::ts::TsSection,
    s: usize,
) -> Result<String, Error> {
    write_traces(&dir.join("traces"), &outcome.traces)?;
    for fig in ts_case::figures(outcome, section, s) {
        figure(&fig, dir)?;
    }
    let text = to_json(&ts_case::metrics_file(case, outcome))?;
    write(&dir.join("metrics.json"), text.as_bytes())?;
    Ok(text)
}

/// `tsftc campaign` on a `[ts]` case: runs.csv and campaign.json (settings, pass rates, runs).
///
/// # Errors
/// As [`write()`].
pub fn write_ts_campaign(dir: &Path, c: &TsCampaignResult) -> Result<(), Error> {
    write(&dir.join("runs.csv"), ts_case::campaign_csv(c).as_bytes())?;
    write(&dir.join("campaign.json"), to_json(c)?.as_bytes())
}

/// `tsftc run` on a `[ts]` case, staged and renamed into place as [`write_run`].
///
/// # Errors
/// As [`write_run`].
pub fn write_ts_run(target: &Path, overwrite: Overwrite, r: &TsRunReport) -> Result<(), Error> {
    let p = &r.pipeline;
    report::replace_dir_atomically::<Error>(target, overwrite, |dir| {
        for fig in &r.figures {
            figure(fig, dir)?;
        }
        write(&dir.join("report.html"), r.html.as_bytes())?;
        write(&dir.join("summary.json"), to_json(&r.summary)?.as_bytes())?;
        write(
            &dir.join("design.json"),
            to_json(&p.design.design)?.as_bytes(),
        )?;
        write_traces(&dir.join("traces"), &p.sim.traces)?;
        if let Some(c) = &p.campaign {
            write(
                &dir.join("campaign-runs.csv"),
                ts_case::campaign_csv(c).as_bytes(),
            )?;
        }
        Ok(())
    })
}

/// Writes an embedded case's TOML to `path`, which must not exist (a user's file is never
/// overwritten).
///
/// # Errors
/// [`Error::Input`] when `path` exists; as [`write()`].
pub fn write_case_file(path: &Path, text: &str) -> Result<(), Error> {
    if path.exists() {
        return Err(Error::Input(format!(
            "{}: already exists; not overwritten",
            path.display()
        )));
    }
    write(path, text.as_bytes())
}
