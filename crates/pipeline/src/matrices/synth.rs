//! Synthesis on raw matrices (`tsftc synth controller|observer MODEL.json`): the observer of
//! METHOD.md §3 and the SOF PDC controller of §5 for a model file, with their JSON records.

use crate::matrices::model_file::ModelFile;
use crate::Error;
use serde::Serialize;
use synth::controller::{design_controller, ControllerOptions, Relaxation};
use synth::descriptor::Plant;
use synth::observer::{design_observer, ObserverOptions, ObserverStructure, ObserverVariant};
use synth::LmiReport;

fn need<'a, T>(v: &'a Option<T>, key: &str, file: &str, cmd: &str) -> Result<&'a T, Error> {
    v.as_ref()
        .ok_or_else(|| Error::Input(format!("{file}: `synth {cmd}` needs key '{key}'")))
}

/// `synth controller --json` output; keys are a contract.
#[derive(Debug, Serialize)]
pub struct ControllerOut {
    /// A verified design was found.
    pub feasible: bool,
    /// Gains K_k, one per rule (empty when infeasible).
    #[serde(rename = "K")]
    pub k: Vec<Vec<Vec<f64>>>,
    /// The certified decay rate (the requested one when infeasible).
    pub alpha: f64,
    /// The relaxation used.
    pub relaxation: Relaxation,
    /// Eigenvalues of every pair A_j + B_j K_k C.
    pub loop_eigenvalues: Vec<Vec<Vec<[f64; 2]>>>,
    /// Solver statistics and re-check of the final solve.
    pub lmi: Option<LmiReport>,
    /// Why it is infeasible.
    pub message: Option<String>,
}

/// `synth observer --json` output; keys are a contract.
#[derive(Debug, Serialize)]
pub struct ObserverOut {
    /// A verified design was found.
    pub feasible: bool,
    /// The L2 bound γ of the estimation error.
    pub gamma: Option<f64>,
    /// The mismatch scaling λ.
    pub lambda: Option<f64>,
    /// Eigenvalues of the error dynamics per rule.
    pub error_eigenvalues: Vec<Vec<[f64; 2]>>,
    /// The whole design.
    pub design: Option<synth::observer::ObserverDesign>,
    /// Why it is infeasible.
    pub message: Option<String>,
}

/// `--relaxation NAME`.
///
/// # Errors
/// [`Error::Input`] naming the accepted names.
pub fn parse_relaxation(s: &str) -> Result<Relaxation, Error> {
    s.parse()
        .map_err(|why: String| Error::Input(format!("--{why}")))
}

/// `--structure NAME`.
///
/// # Errors
/// [`Error::Input`] naming the accepted names.
pub fn parse_structure(s: &str) -> Result<ObserverStructure, Error> {
    match s {
        "paper" => Ok(ObserverStructure::Paper),
        "injection" => Ok(ObserverStructure::Injection),
        other => Err(Error::Input(format!(
            "--structure '{other}': expected paper or injection"
        ))),
    }
}

/// `--variant NAME`.
///
/// # Errors
/// [`Error::Input`] naming the accepted names.
pub fn parse_variant(s: &str) -> Result<ObserverVariant, Error> {
    match s {
        "perturbation" => Ok(ObserverVariant::Perturbation),
        "augmented" => Ok(ObserverVariant::Augmented),
        other => Err(Error::Input(format!(
            "--variant '{other}': expected perturbation or augmented"
        ))),
    }
}

/// `--disk CENTRE,RADIUS` or `none`.
///
/// # Errors
/// [`Error::Input`] for anything else, or a non-positive radius.
pub fn parse_disk(s: &str) -> Result<Option<(f64, f64)>, Error> {
    if s.eq_ignore_ascii_case("none") {
        return Ok(None);
    }
    let parts: Vec<&str> = s.split(',').collect();
    let bad = || {
        Error::Input(format!(
            "--disk '{s}': expected CENTRE,RADIUS (e.g. -10,9.8) or none"
        ))
    };
    if parts.len() != 2 {
        return Err(bad());
    }
    let c: f64 = parts[0].trim().parse().map_err(|_| bad())?;
    let r: f64 = parts[1].trim().parse().map_err(|_| bad())?;
    if !(c.is_finite() && r.is_finite() && r > 0.0) {
        return Err(bad());
    }
    Ok(Some((c, r)))
}

/// The SOF PDC controller of METHOD.md §5 for the model file `m` (read from `file`): an
/// infeasible design is a record with `feasible: false`, not an error.
///
/// # Errors
/// [`Error::Input`] when `B` or `C` is missing; synthesis errors other than infeasibility.
pub fn controller(
    m: &ModelFile,
    file: &str,
    opts: &ControllerOptions,
) -> Result<ControllerOut, Error> {
    let b = need(&m.b, "B", file, "controller")?;
    let c = need(&m.c, "C", file, "controller")?;
    Ok(match design_controller(&m.a, b, c, opts) {
        Ok(d) => ControllerOut {
            feasible: true,
            k: d.k.iter().map(tsmodel::rows::to_rows).collect(),
            alpha: d.alpha,
            relaxation: opts.relaxation,
            loop_eigenvalues: d.loop_eigenvalues,
            lmi: Some(d.lmi),
            message: None,
        },
        Err(e @ synth::SynthError::Infeasible { .. }) => ControllerOut {
            feasible: false,
            k: vec![],
            alpha: opts.decay,
            relaxation: opts.relaxation,
            loop_eigenvalues: vec![],
            // the deciding solve's statistics, so an infeasible answer says how it was decided
            lmi: match &e {
                synth::SynthError::Infeasible { report, .. } => report.as_deref().cloned(),
                _ => None,
            },
            message: Some(e.to_string()),
        },
        Err(e) => return Err(e.into()),
    })
}

/// The descriptor observer of METHOD.md §3 for the model file `m` (read from `file`): an
/// infeasible design is a record with `feasible: false`, not an error.
///
/// # Errors
/// [`Error::Input`] when `B`, `C`, `Bd` or `Df` is missing or the options are out of range;
/// synthesis errors other than infeasibility.
pub fn observer(m: &ModelFile, file: &str, opts: &ObserverOptions) -> Result<ObserverOut, Error> {
    let b = need(&m.b, "B", file, "observer")?;
    let c = need(&m.c, "C", file, "observer")?;
    let bd = need(&m.bd, "Bd", file, "observer")?;
    let df = need(&m.df, "Df", file, "observer")?;
    let weight_lambda = opts.weight_lambda;
    if !(weight_lambda.is_finite() && weight_lambda >= 0.0) {
        return Err(Error::Input(format!(
            "--weight-lambda {weight_lambda}: must be finite and ≥ 0"
        )));
    }
    let plant = Plant::new(
        m.a.clone(),
        b.clone(),
        c.clone(),
        bd.clone(),
        df.clone(),
        None,
    )?;
    Ok(match design_observer(&plant, opts) {
        Ok(d) => ObserverOut {
            feasible: true,
            gamma: Some(d.gamma),
            lambda: Some(d.lambda),
            error_eigenvalues: d.error_eigenvalues.clone(),
            design: Some(d),
            message: None,
        },
        Err(e @ synth::SynthError::Infeasible { .. }) => ObserverOut {
            feasible: false,
            gamma: None,
            lambda: None,
            error_eigenvalues: vec![],
            design: None,
            message: Some(e.to_string()),
        },
        Err(e) => return Err(e.into()),
    })
}
