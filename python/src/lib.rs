//! `tsftc._tsftc`: the native half of the Python package. A thin layer over the `pipeline`
//! library: numpy arrays become matrices, records come back as the same JSON the command line
//! writes (the Python half turns them into dicts and traces into numpy arrays), errors become
//! `ValueError` (bad input) or `tsftc.DesignError` (a stage that failed on good input). The GIL
//! is released while the pipeline works.

use nalgebra::DMatrix;
use numpy::{PyArray2, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;

pyo3::create_exception!(
    _tsftc,
    DesignError,
    PyRuntimeError,
    "A design stage ran on good input and failed: infeasible or unverified LMIs, a certificate \
     that does not hold, a solver or simulation failure."
);

/// Bad input → `ValueError`; anything else → `DesignError`.
fn py_err(e: pipeline::Error) -> PyErr {
    if e.is_bad_input() {
        PyValueError::new_err(e.to_string())
    } else {
        DesignError::new_err(e.to_string())
    }
}

fn json<T: serde::Serialize>(v: &T) -> PyResult<String> {
    pipeline::output::to_json(v).map_err(py_err)
}

fn matrix(a: &PyReadonlyArray2<'_, f64>) -> DMatrix<f64> {
    let v = a.as_array();
    DMatrix::from_fn(v.nrows(), v.ncols(), |i, j| v[(i, j)])
}

fn matrices(a: &PyReadonlyArray3<'_, f64>) -> Vec<DMatrix<f64>> {
    let v = a.as_array();
    let (r, n, m) = v.dim();
    (0..r)
        .map(|k| DMatrix::from_fn(n, m, |i, j| v[(k, i, j)]))
        .collect()
}

/// The model of METHOD.md §1 from arrays (A and B as r × n × n and r × n × m stacks), checked
/// as a model file is.
fn model(
    a: PyReadonlyArray3<'_, f64>,
    b: Option<PyReadonlyArray3<'_, f64>>,
    c: Option<PyReadonlyArray2<'_, f64>>,
    bd: Option<PyReadonlyArray2<'_, f64>>,
    cz: Option<PyReadonlyArray2<'_, f64>>,
    df: Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<pipeline::matrices::model_file::ModelFile> {
    pipeline::matrices::model_file::ModelFile::new(
        "arguments",
        matrices(&a),
        b.as_ref().map(matrices),
        c.as_ref().map(matrix),
        bd.as_ref().map(matrix),
        cz.as_ref().map(matrix),
        df.as_ref().map(matrix),
    )
    .map_err(py_err)
}

/// `tsftc analyze --json` on arrays.
#[pyfunction]
#[pyo3(signature = (a, b=None, c=None, bd=None, cz=None))]
fn analyze(
    py: Python<'_>,
    a: PyReadonlyArray3<'_, f64>,
    b: Option<PyReadonlyArray3<'_, f64>>,
    c: Option<PyReadonlyArray2<'_, f64>>,
    bd: Option<PyReadonlyArray2<'_, f64>>,
    cz: Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<String> {
    let m = model(a, b, c, bd, cz, None)?;
    let report = py
        .detach(|| pipeline::matrices::analyze::analyze(&m))
        .map_err(py_err)?;
    json(&report)
}

/// `tsftc synth observer --json` on arrays; infeasible raises `DesignError`.
#[pyfunction]
#[pyo3(signature = (a, b, c, bd, df, structure, variant, disk, weight_lambda))]
#[allow(clippy::too_many_arguments)]
fn synth_observer(
    py: Python<'_>,
    a: PyReadonlyArray3<'_, f64>,
    b: PyReadonlyArray3<'_, f64>,
    c: PyReadonlyArray2<'_, f64>,
    bd: PyReadonlyArray2<'_, f64>,
    df: PyReadonlyArray2<'_, f64>,
    structure: &str,
    variant: &str,
    disk: Option<(f64, f64)>,
    weight_lambda: f64,
) -> PyResult<String> {
    let m = model(a, Some(b), Some(c), Some(bd), None, Some(df))?;
    let opts = synth::observer::ObserverOptions {
        structure: pipeline::matrices::synth::parse_structure(structure).map_err(py_err)?,
        variant: pipeline::matrices::synth::parse_variant(variant).map_err(py_err)?,
        disk,
        weight_lambda,
        ..Default::default()
    };
    let out = py
        .detach(|| pipeline::matrices::synth::observer(&m, "arguments", &opts))
        .map_err(py_err)?;
    match &out.message {
        Some(msg) if !out.feasible => Err(DesignError::new_err(msg.clone())),
        _ => json(&out),
    }
}

/// `tsftc synth controller --json` on arrays; infeasible raises `DesignError`.
#[pyfunction]
#[pyo3(signature = (a, b, c, relaxation, decay, max_decay))]
fn synth_controller(
    py: Python<'_>,
    a: PyReadonlyArray3<'_, f64>,
    b: PyReadonlyArray3<'_, f64>,
    c: PyReadonlyArray2<'_, f64>,
    relaxation: &str,
    decay: f64,
    max_decay: bool,
) -> PyResult<String> {
    let m = model(a, Some(b), Some(c), None, None, None)?;
    let opts = synth::controller::ControllerOptions {
        relaxation: pipeline::matrices::synth::parse_relaxation(relaxation).map_err(py_err)?,
        decay,
        max_decay,
        ..Default::default()
    };
    let out = py
        .detach(|| pipeline::matrices::synth::controller(&m, "arguments", &opts))
        .map_err(py_err)?;
    match &out.message {
        Some(msg) if !out.feasible => Err(DesignError::new_err(msg.clone())),
        _ => json(&out),
    }
}

/// The default options of the library, as JSON (`{"observer": …, "controller": …}`), so the
/// Python signatures show the same defaults as the command line.
#[pyfunction]
fn defaults() -> PyResult<String> {
    json(&serde_json::json!({
        "observer": synth::observer::ObserverOptions::default(),
        "controller": synth::controller::ControllerOptions::default(),
    }))
}

fn load_case(case: &str) -> PyResult<pipeline::case::Case> {
    pipeline::case::Case::load(Some(case)).map_err(py_err)
}

fn design_from(origin: &str, text: &str) -> PyResult<pipeline::design::DesignFile> {
    pipeline::design::parse_design(std::path::Path::new(origin), text).map_err(py_err)
}

/// `tsftc verify DESIGN --json`: the certificate of a stored design (JSON text). A certificate
/// that does not hold raises `DesignError`.
#[pyfunction]
fn certify(py: Python<'_>, design_json: &str) -> PyResult<String> {
    let d = design_from("design", design_json)?;
    let cert = py.detach(|| pipeline::design::verify(&d)).map_err(py_err)?;
    if !cert.verified {
        return Err(DesignError::new_err(format!(
            "certificate NOT verified: η = {:.4}, worst re-evaluated eigenvalue {:.3e}",
            cert.eta, cert.worst_eigenvalue
        )));
    }
    json(&cert)
}

/// The FTC certificate (METHOD.md §6) of an observer (its `design` record, JSON) and gains
/// designed on arrays. A certificate that does not hold raises `DesignError`.
#[pyfunction]
#[pyo3(signature = (a, b, c, bd, df, observer_json, k, margin))]
#[allow(clippy::too_many_arguments)]
fn certify_matrices(
    py: Python<'_>,
    a: PyReadonlyArray3<'_, f64>,
    b: PyReadonlyArray3<'_, f64>,
    c: PyReadonlyArray2<'_, f64>,
    bd: PyReadonlyArray2<'_, f64>,
    df: PyReadonlyArray2<'_, f64>,
    observer_json: &str,
    k: PyReadonlyArray3<'_, f64>,
    margin: f64,
) -> PyResult<String> {
    let m = model(a, Some(b), Some(c), Some(bd), None, Some(df))?;
    let observer: synth::observer::ObserverDesign = serde_json::from_str(observer_json)
        .map_err(|e| PyValueError::new_err(format!("observer: not an observer design: {e}")))?;
    let gains = matrices(&k);
    let cert = py
        .detach(|| pipeline::design::certify_matrices(&m, "arguments", &observer, &gains, margin))
        .map_err(py_err)?;
    verified(cert)
}

/// The certificate as JSON, or `DesignError` when it does not hold.
fn verified(cert: synth::certificate::Certificate) -> PyResult<String> {
    if !cert.verified {
        return Err(DesignError::new_err(format!(
            "certificate NOT verified: η = {:.4}, worst re-evaluated eigenvalue {:.3e}",
            cert.eta, cert.worst_eigenvalue
        )));
    }
    json(&cert)
}

/// `tsftc design CASE --json`: design.json's text.
#[pyfunction]
fn design_case(py: Python<'_>, case: &str) -> PyResult<String> {
    let case = load_case(case)?;
    let designed = py
        .detach(|| pipeline::law::design_case(&case))
        .map_err(py_err)?;
    json(&designed.design)
}

/// `tsftc run CASE [--out DIR] [--force]`: summary.json's text; the report is written only when
/// `out` is given (and only over a directory tsftc wrote, unless `force`).
#[pyfunction]
#[pyo3(signature = (case, out=None, force=false))]
fn run_case(py: Python<'_>, case: &str, out: Option<PathBuf>, force: bool) -> PyResult<String> {
    let case = load_case(case)?;
    let overwrite = if force {
        report::Overwrite::Force
    } else {
        report::Overwrite::OwnOnly
    };
    if let Some(dir) = &out {
        report::check_ownership(dir, overwrite).map_err(|e| py_err(pipeline::Error::Output(e)))?;
    }
    py.detach(|| -> Result<_, pipeline::Error> {
        let r = pipeline::run::run(&case, &pipeline::Silent)?;
        if let Some(dir) = &out {
            pipeline::output::write_run(dir, overwrite, &r)?;
        }
        pipeline::output::to_json(&r.summary)
    })
    .map_err(py_err)
}

/// A trace as `(run, column names, samples × columns array)`.
type PyTrace<'py> = (String, Vec<String>, Bound<'py, PyArray2<f64>>);

/// `tsftc simulate CASE [--design D] --json`: metrics.json's text and the five traces.
/// A design made for another plant is refused unless `plant_differs`, as on the command line.
#[pyfunction]
#[pyo3(signature = (case, design_json=None, plant_differs=false))]
fn simulate<'py>(
    py: Python<'py>,
    case: &str,
    design_json: Option<&str>,
    plant_differs: bool,
) -> PyResult<(String, Vec<PyTrace<'py>>)> {
    let case = load_case(case)?;
    let stored = design_json.map(|t| design_from("design", t)).transpose()?;
    let outcome = py
        .detach(|| -> Result<_, pipeline::Error> {
            let (designed, mismatch) = match stored {
                Some(d) => pipeline::law::with_stored_design(&case, d, "design", plant_differs)?,
                None => (pipeline::law::design_case(&case)?, None),
            };
            let mut outcome = pipeline::simulate::simulate(&case, &designed)?;
            outcome.set_design_mismatch(mismatch);
            Ok(outcome)
        })
        .map_err(py_err)?;
    let metrics = json(&pipeline::simulate::metrics_file(&case, &outcome))?;
    Ok((metrics, py_traces(py, &outcome.traces)?))
}

/// Named traces as [`PyTrace`]s.
fn py_traces<'py>(
    py: Python<'py>,
    named: &[(String, sim::run::Trace)],
) -> PyResult<Vec<PyTrace<'py>>> {
    let mut traces = Vec::with_capacity(named.len());
    for (name, trace) in named {
        let rows: Vec<Vec<f64>> = trace.rows().map(<[f64]>::to_vec).collect();
        let array = if rows.is_empty() {
            PyArray2::zeros(py, [0, trace.columns.len()], false)
        } else {
            PyArray2::from_vec2(py, &rows).map_err(|e| DesignError::new_err(e.to_string()))?
        };
        traces.push((name.clone(), trace.columns.clone(), array));
    }
    Ok(traces)
}

/// `tsftc campaign CASE --runs N --seed S --threads T --json`: the campaign's summary.json and
/// its records (campaign.json), as one JSON object `{"summary": …, "campaign": …}`.
#[pyfunction]
#[pyo3(signature = (case, runs=None, seed=None, threads=0))]
fn campaign(
    py: Python<'_>,
    case: &str,
    runs: Option<usize>,
    seed: Option<u64>,
    threads: usize,
) -> PyResult<String> {
    let case = load_case(case)?;
    let c = py
        .detach(|| -> Result<_, pipeline::Error> {
            let designed = pipeline::law::design_case(&case)?;
            let plan = pipeline::campaign::plan(&case, &designed.plant);
            pipeline::campaign::run_campaign(
                &case,
                &designed,
                runs.unwrap_or(plan.runs),
                seed.unwrap_or(plan.seed),
                (0, 1),
                threads,
                &pipeline::Silent,
            )
        })
        .map_err(py_err)?;
    json(&serde_json::json!({
        "summary": pipeline::campaign::summary(&c.result),
        "campaign": c.result,
    }))
}

/// The native module.
#[pymodule]
fn _tsftc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("DesignError", m.py().get_type::<DesignError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(analyze, m)?)?;
    m.add_function(wrap_pyfunction!(synth_observer, m)?)?;
    m.add_function(wrap_pyfunction!(synth_controller, m)?)?;
    m.add_function(wrap_pyfunction!(defaults, m)?)?;
    m.add_function(wrap_pyfunction!(certify, m)?)?;
    m.add_function(wrap_pyfunction!(certify_matrices, m)?)?;
    m.add_function(wrap_pyfunction!(design_case, m)?)?;
    m.add_function(wrap_pyfunction!(run_case, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(campaign, m)?)?;
    Ok(())
}
