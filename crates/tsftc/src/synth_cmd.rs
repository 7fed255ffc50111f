//! `tsftc synth controller|observer MODEL.json`: the synthesis steps on raw matrices.

use crate::error::CliError;
use crate::model_file::ModelFile;
use crate::SynthCommand;
use serde::Serialize;
use synth::controller::{design_controller, ControllerOptions, Relaxation};
use synth::descriptor::Plant;
use synth::observer::{design_observer, ObserverOptions, ObserverStructure, ObserverVariant};
use synth::LmiReport;

fn need<'a, T>(v: &'a Option<T>, key: &str, file: &str, cmd: &str) -> Result<&'a T, CliError> {
    v.as_ref()
        .ok_or_else(|| CliError::Input(format!("{file}: `synth {cmd}` needs key '{key}'")))
}

/// `synth controller --json` output; keys are a contract.
#[derive(Serialize)]
struct ControllerOut {
    feasible: bool,
    #[serde(rename = "K")]
    k: Vec<Vec<Vec<f64>>>,
    alpha: f64,
    relaxation: Relaxation,
    loop_eigenvalues: Vec<Vec<Vec<[f64; 2]>>>,
    lmi: Option<LmiReport>,
    message: Option<String>,
}

/// `synth observer --json` output; keys are a contract.
#[derive(Serialize)]
struct ObserverOut {
    feasible: bool,
    gamma: Option<f64>,
    lambda: Option<f64>,
    error_eigenvalues: Vec<Vec<[f64; 2]>>,
    design: Option<synth::observer::ObserverDesign>,
    message: Option<String>,
}

fn parse_disk(s: &str) -> Result<Option<(f64, f64)>, CliError> {
    if s.eq_ignore_ascii_case("none") {
        return Ok(None);
    }
    let parts: Vec<&str> = s.split(',').collect();
    let bad = || {
        CliError::Input(format!(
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

fn print<T: Serialize>(v: &T) -> Result<(), CliError> {
    println!(
        "{}",
        serde_json::to_string_pretty(v).map_err(|e| CliError::Failed(e.to_string()))?
    );
    Ok(())
}

/// Runs one synth subcommand; an infeasible design prints `feasible: false` and exits 1.
pub fn run(cmd: SynthCommand) -> Result<(), CliError> {
    match cmd {
        SynthCommand::Controller {
            model,
            relaxation,
            decay,
            max_decay,
            json,
        } => {
            let file = model.display().to_string();
            let m = ModelFile::read(&model)?;
            let b = need(&m.b, "B", &file, "controller")?;
            let c = need(&m.c, "C", &file, "controller")?;
            let relaxation = match relaxation.as_str() {
                "all-pairs" => Relaxation::AllPairs,
                "tuan" => Relaxation::Tuan,
                other => {
                    return Err(CliError::Input(format!(
                        "--relaxation '{other}': expected all-pairs or tuan"
                    )))
                }
            };
            let opts = ControllerOptions {
                relaxation,
                decay,
                max_decay,
                ..Default::default()
            };
            let out = match design_controller(&m.a, b, c, &opts) {
                Ok(d) => ControllerOut {
                    feasible: true,
                    k: d.k.iter().map(tsmodel::rows::to_rows).collect(),
                    alpha: d.alpha,
                    relaxation,
                    loop_eigenvalues: d.loop_eigenvalues,
                    lmi: Some(d.lmi),
                    message: None,
                },
                Err(e @ synth::SynthError::Infeasible { .. }) => ControllerOut {
                    feasible: false,
                    k: vec![],
                    alpha: decay,
                    relaxation,
                    loop_eigenvalues: vec![],
                    lmi: None,
                    message: Some(e.to_string()),
                },
                Err(e) => return Err(e.into()),
            };
            if json {
                print(&out)?;
            } else if out.feasible {
                println!(
                    "controller ({relaxation:?}), α = {:.4}: K = {:?}",
                    out.alpha, out.k
                );
            }
            match out.message {
                Some(msg) if !out.feasible => Err(CliError::Failed(msg)),
                _ => Ok(()),
            }
        }
        SynthCommand::Observer {
            model,
            structure,
            variant,
            disk,
            weight_lambda,
            json,
        } => {
            let file = model.display().to_string();
            let m = ModelFile::read(&model)?;
            let b = need(&m.b, "B", &file, "observer")?;
            let c = need(&m.c, "C", &file, "observer")?;
            let bd = need(&m.bd, "Bd", &file, "observer")?;
            let df = need(&m.df, "Df", &file, "observer")?;
            let structure = match structure.as_str() {
                "paper" => ObserverStructure::Paper,
                "injection" => ObserverStructure::Injection,
                other => {
                    return Err(CliError::Input(format!(
                        "--structure '{other}': expected paper or injection"
                    )))
                }
            };
            let variant = match variant.as_str() {
                "perturbation" => ObserverVariant::Perturbation,
                "augmented" => ObserverVariant::Augmented,
                other => {
                    return Err(CliError::Input(format!(
                        "--variant '{other}': expected perturbation or augmented"
                    )))
                }
            };
            if !(weight_lambda.is_finite() && weight_lambda >= 0.0) {
                return Err(CliError::Input(format!(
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
            let opts = ObserverOptions {
                structure,
                variant,
                disk: parse_disk(&disk)?,
                weight_lambda,
                ..Default::default()
            };
            let out = match design_observer(&plant, &opts) {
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
            };
            if json {
                print(&out)?;
            } else if let (Some(g), Some(l)) = (out.gamma, out.lambda) {
                println!("observer ({structure:?}, {variant:?}): γ = {g:.4}, λ = {l:.4}, error eigenvalues {:?}", out.error_eigenvalues);
            }
            match out.message {
                Some(msg) => Err(CliError::Failed(msg)),
                None => Ok(()),
            }
        }
    }
}
