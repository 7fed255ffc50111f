//! `tsftc`: robust fault-tolerant control of T–S fuzzy systems from the command line.
//!
//! Exit codes: 0 ok; 1 a stage failed (infeasible design, certificate not verified, solver
//! failure); 2 bad input (file, key, value).

//! The binary only parses arguments, calls the `pipeline` library, prints, and maps errors to
//! exit codes; every file it writes goes through `pipeline::output`.

// The doc comments below are clap's --help texts, where <case-name> is a placeholder, not HTML.
#![allow(rustdoc::invalid_html_tags)]

use clap::{Parser, Subcommand};
use pipeline::label::Label;
use pipeline::matrices::{analyze, model_file};
use pipeline::output;
use pipeline::Error;
use pipeline::{bench, campaign, case, design, law, run, simulate};
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "tsftc",
    version,
    about = "Robust fault-tolerant control of Takagi–Sugeno fuzzy systems"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The doc of every `--force`: only commands that write an output directory take it.
const FORCE_DOC: &str = "Allow --out to replace or write into an existing directory that tsftc did not write (never a regular file)";

#[derive(Subcommand)]
enum Command {
    /// The whole pipeline on a case: fit, observer, controller, certificate, simulations, report.
    Run {
        /// Case file (TOML) or the name of an embedded case (default: vehicle-paper).
        case: Option<String>,
        /// Output directory (default ./tsftc-out/<case-name>/); replaced atomically.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, help = FORCE_DOC)]
        force: bool,
    },
    /// List the embedded cases, or write one out as a starting point.
    Cases {
        /// Write this embedded case as TOML (and the case format's JSON Schema beside it, for
        /// TOML editors, when none is there).
        #[arg(long, conflicts_with = "schema")]
        write: Option<String>,
        /// Print the JSON Schema of the case format (with --to: write it there).
        #[arg(long)]
        schema: bool,
        /// Where to write (default ./NAME.toml); an existing file is never overwritten.
        #[arg(long)]
        to: Option<PathBuf>,
    },
    /// Vertex eigenvalues, common quadratic stability, decay rate and L2 gain of MODEL.json.
    Analyze {
        /// Model file: {"A": [...], "B"?, "C"?, "Bd"?, "Cz"?, "Df"?} as nested row-major arrays.
        model: PathBuf,
        /// Print one JSON object instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// Fit the T–S memberships and stiffnesses to the tyre curves; write fit.json and the figure.
    Fit {
        /// Case file (TOML) or the name of an embedded case (default: vehicle-paper).
        case: Option<String>,
        /// Output directory (default ./tsftc-out/<case-name>/); files go directly into it.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, help = FORCE_DOC)]
        force: bool,
        /// Print fit.json on stdout instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// Fit → observer → controller → certificate; write design.json.
    Design {
        /// Case file (TOML) or the name of an embedded case (default: vehicle-paper).
        case: Option<String>,
        /// Output directory (default ./tsftc-out/<case-name>/); files go directly into it.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, help = FORCE_DOC)]
        force: bool,
        /// Print design.json on stdout instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// Closed-loop simulations (FTC / no FTC, with / without faults, u = 0), traces and Figs 3–6.
    Simulate {
        /// Case file (TOML) or the name of an embedded case (default: vehicle-paper).
        case: Option<String>,
        /// A design.json to simulate (default: design first).
        #[arg(long)]
        design: Option<PathBuf>,
        /// Output directory (default ./tsftc-out/<case-name>/); files go directly into it.
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, help = FORCE_DOC)]
        force: bool,
        /// Print metrics.json on stdout.
        #[arg(long)]
        json: bool,
        /// Replay run I of the case's campaign (sampled plant and scenario) instead.
        #[arg(long)]
        replay: Option<usize>,
        /// Campaign seed for --replay (default: the case's).
        #[arg(long)]
        seed: Option<u64>,
        /// With --design: the case's plant is meant to differ from the design's (a robustness
        /// study); without it a design made for another plant is refused, naming what differs.
        #[arg(long)]
        plant_differs: bool,
    },
    /// Monte Carlo robustness campaign of the design on sampled nonlinear plants and scenarios.
    #[command(args_conflicts_with_subcommands = true)]
    Campaign {
        /// Case file (TOML) or the name of an embedded case (default: vehicle-paper).
        case: Option<String>,
        /// Number of runs (default: the case's [campaign] runs).
        #[arg(long)]
        runs: Option<usize>,
        /// Seed (default: the case's).
        #[arg(long)]
        seed: Option<u64>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Run only the runs with i mod M = K and write a shard file (K/M).
        #[arg(long)]
        shard: Option<String>,
        /// Output directory (default ./tsftc-out/<case-name>/campaign/).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, help = FORCE_DOC)]
        force: bool,
        #[command(subcommand)]
        action: Option<CampaignAction>,
    },
    /// Times every stage on the embedded case.
    Bench {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Runs of the timed campaign (0 skips it).
        #[arg(long, default_value_t = 1000)]
        campaign_runs: usize,
    },
    /// Synthesis on raw matrices (MODEL.json as for `analyze`).
    #[command(subcommand)]
    Synth(SynthCommand),
    /// Sweep a MODEL.json template (numbers may be expressions of the parameters) over a grid:
    /// controller synthesis per point and condition, sweep.csv, counts.json and the feasibility map.
    Sweep(SweepArgs),
    /// Re-run the certificate from the gains stored in design.json; exit 1 if it fails.
    Verify {
        /// A design.json written by `tsftc design`.
        design: PathBuf,
        /// Print the certificate as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::Args)]
struct SweepArgs {
    /// Model template: MODEL.json whose numbers may be strings with expressions of the
    /// parameters, e.g. "-b + 6".
    template: PathBuf,
    /// A swept parameter NAME=START:STEP:STOP (repeat for more; the map uses the first two).
    #[arg(long = "param", required = true)]
    params: Vec<String>,
    /// Conditions, comma-separated: all-pairs, tuan, kim-lee, liu-zhang, polya:D, subdivision:L
    /// (quadratic) or fuzzy-lyapunov:PHI[:RELAXATION] (needs the bound |dh_k/dt| ≤ PHI).
    #[arg(long, value_delimiter = ',', required = true)]
    relaxation: Vec<String>,
    /// Decay rate α of the quadratic conditions (default 0: stabilisation).
    #[arg(long, default_value_t = 0.0)]
    decay: f64,
    /// Output directory (default ./tsftc-out/sweep-<template name>/).
    #[arg(long)]
    out: Option<PathBuf>,
    #[arg(long, help = FORCE_DOC)]
    force: bool,
}

/// `tsftc sweep`: everything is checked before the first solve, so bad input costs nothing.
fn sweep(args: SweepArgs) -> Result<(), Error> {
    let overwrite = overwrite(args.force);
    use pipeline::matrices::sweep;
    let params = args
        .params
        .iter()
        .map(|p| sweep::parse_param(p))
        .collect::<Result<Vec<_>, _>>()?;
    sweep::grid_size(&params)?;
    let conditions = args
        .relaxation
        .iter()
        .map(|c| sweep::parse_condition(c))
        .collect::<Result<Vec<_>, _>>()?;
    let text = std::fs::read_to_string(&args.template).map_err(|source| Error::Read {
        path: args.template.clone(),
        source,
    })?;
    let template = sweep::Template::parse(&args.template.display().to_string(), &text, &params)?;
    let stem = args
        .template
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "template".into());
    // refuse an output directory that is not ours before the work
    let target = args
        .out
        .clone()
        .unwrap_or_else(|| std::path::Path::new("tsftc-out").join(format!("sweep-{stem}")));
    report::check_ownership(&target, overwrite)?;
    let result = sweep::run(
        &template,
        &conditions,
        &sweep::SweepOptions { decay: args.decay },
    )?;
    let dir = output::out_dir(Some(target), "", overwrite)?;
    output::write_sweep(&dir, &result)?;
    print!("{}", sweep::summary(&result));
    println!("wrote {}", dir.display());
    Ok(())
}

#[derive(Subcommand)]
enum CampaignAction {
    /// Merge shard files (from directories or files) into one campaign result.
    Merge {
        /// Directories holding shard-*.json files, or the files themselves.
        inputs: Vec<PathBuf>,
        /// Output directory (default: the first input directory).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, help = FORCE_DOC)]
        force: bool,
    },
}

#[derive(Subcommand)]
enum SynthCommand {
    /// Static output-feedback PDC gains (needs A, B, C).
    Controller {
        /// Model file.
        model: PathBuf,
        /// Rule-pair conditions: all-pairs, tuan, kim-lee, liu-zhang, polya:D (Pólya degree D) or subdivision:L (2^L simplex pieces).
        #[arg(long, default_value = "all-pairs")]
        relaxation: String,
        /// Decay rate α (1/s; 0: stabilisation only); omit with --max-decay. Default: the
        /// library's and the paper case's (`ControllerOptions::default()`).
        #[arg(long, default_value_t = synth::controller::ControllerOptions::default().decay)]
        decay: f64,
        /// Bisect for the largest decay rate.
        #[arg(long)]
        max_decay: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Descriptor observer (needs A, B, C, Bd, Df).
    Observer {
        /// Model file.
        model: PathBuf,
        /// paper or injection (default: the library's and the paper case's, paper; a test keeps
        /// the two equal).
        #[arg(long, default_value = "paper")]
        structure: String,
        /// perturbation or augmented.
        #[arg(long, default_value = "perturbation")]
        variant: String,
        /// Disk pole region CENTRE,RADIUS (complex plane; e.g. --disk=-10,9.8), or "none".
        #[arg(long, default_value = "-10,9.8", allow_hyphen_values = true)]
        disk: String,
        /// Objective weight of λ². Default: the library's (`ObserverOptions::default()`).
        #[arg(long, default_value_t = synth::observer::ObserverOptions::default().weight_lambda)]
        weight_lambda: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

/// Prints one line per finished stage and a campaign progress bar on a terminal.
struct Console {
    bar: std::sync::Mutex<Option<indicatif::ProgressBar>>,
}

impl Console {
    fn new() -> Self {
        Self {
            bar: std::sync::Mutex::new(None),
        }
    }
}

fn stage_line(name: &str, figure: &str, seconds: f64) {
    println!("{name:<12} {figure:<64} {seconds:>8.3} s");
}

impl pipeline::Progress for Console {
    fn stage(&self, name: &str, figure: &str, seconds: f64) {
        stage_line(name, figure, seconds);
    }
    /// A bar with rate and ETA on stderr; indicatif draws it only when stderr is a terminal,
    /// so logs and pipes stay clean.
    fn campaign_start(&self, runs: usize) {
        let bar = indicatif::ProgressBar::new(runs as u64);
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "campaign [{bar:40}] {pos}/{len} runs, {rate}, ETA {eta}",
        ) {
            bar.set_style(style.progress_chars("=> ").with_key(
                "rate",
                |state: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                    let _ = write!(w, "{:.0} runs/s", state.per_sec());
                },
            ));
        }
        *self.bar.lock().unwrap_or_else(|e| e.into_inner()) = Some(bar);
    }
    fn campaign_run_done(&self) {
        if let Some(bar) = &*self.bar.lock().unwrap_or_else(|e| e.into_inner()) {
            bar.inc(1);
        }
    }
    fn campaign_end(&self) {
        if let Some(bar) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).take() {
            bar.finish_and_clear();
        }
    }
}

/// Loads a case and prints its plausibility warnings on stderr (the case still runs).
fn load_case(arg: Option<&str>) -> Result<case::Case, Error> {
    let case = case::Case::load(arg)?;
    for w in case.plausibility_warnings() {
        eprintln!("tsftc: warning: {w}");
    }
    Ok(case)
}

/// Bad input found after the case was read (a stage that refuses the case's settings, e.g. an
/// observer structure that does not fit its sensors) names the case file when the case came
/// from one, so every exit-2 message says where to look.
fn naming_case_file(arg: Option<&str>, e: Error) -> Error {
    match arg {
        Some(path)
            if e.is_bad_input()
                && std::path::Path::new(path).is_file()
                && !e.to_string().contains(path) =>
        {
            Error::Input(format!("{path}: {e}"))
        }
        _ => e,
    }
}

fn print_json<T: serde::Serialize>(v: &T) -> Result<(), Error> {
    println!("{}", output::to_json(v)?);
    Ok(())
}

fn synth(cmd: SynthCommand) -> Result<(), Error> {
    match cmd {
        SynthCommand::Controller {
            model,
            relaxation,
            decay,
            max_decay,
            json,
        } => {
            let m = model_file::ModelFile::read(&model)?;
            let relaxation = pipeline::matrices::synth::parse_relaxation(&relaxation)?;
            let opts = synth::controller::ControllerOptions {
                relaxation,
                decay,
                max_decay,
                ..Default::default()
            };
            let out =
                pipeline::matrices::synth::controller(&m, &model.display().to_string(), &opts)?;
            if json {
                print_json(&out)?;
            } else if out.feasible {
                println!(
                    "controller ({}), α = {:.4}: K = {:?}",
                    relaxation.label(),
                    out.alpha,
                    out.k
                );
            }
            match out.message {
                Some(msg) if !out.feasible => Err(Error::Failed(msg)),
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
            let m = model_file::ModelFile::read(&model)?;
            let opts = synth::observer::ObserverOptions {
                structure: pipeline::matrices::synth::parse_structure(&structure)?,
                variant: pipeline::matrices::synth::parse_variant(&variant)?,
                disk: pipeline::matrices::synth::parse_disk(&disk)?,
                weight_lambda,
                ..Default::default()
            };
            let out = pipeline::matrices::synth::observer(&m, &model.display().to_string(), &opts)?;
            if json {
                print_json(&out)?;
            } else if let (Some(g), Some(l)) = (out.gamma, out.lambda) {
                println!(
                    "observer ({}, {}): γ = {g:.4}, λ = {l:.4}, error eigenvalues {:?}",
                    opts.structure.label(),
                    opts.variant.label(),
                    out.error_eigenvalues
                );
            }
            match out.message {
                Some(msg) => Err(Error::Failed(msg)),
                None => Ok(()),
            }
        }
    }
}

fn cases(write: Option<String>, schema: bool, to: Option<PathBuf>) -> Result<(), Error> {
    if schema {
        let text = case::schema::schema_text();
        match to {
            Some(path) => {
                output::write_new_file(&path, &text)?;
                println!("wrote {}", path.display());
            }
            None => print!("{text}"),
        }
        return Ok(());
    }
    let Some(name) = write else {
        for (name, text) in case::embedded() {
            let c = case::Case::parse(name, text)?;
            println!("{name:<20} {}", c.description);
        }
        return Ok(());
    };
    let (_, text) = case::embedded().find(|(n, _)| *n == name).ok_or_else(|| {
        let names: Vec<&str> = case::embedded().map(|(n, _)| *n).collect();
        Error::Input(format!(
            "no embedded case '{name}' (embedded: {})",
            names.join(", ")
        ))
    })?;
    let path = to.unwrap_or_else(|| PathBuf::from(format!("{name}.toml")));
    // every section a run uses, with the values in force, so the file shows what will run
    let text = case::written::with_every_section(&format!("embedded case '{name}'"), text)?;
    output::write_new_file(&path, &text)?;
    println!("wrote {}", path.display());
    // the schema its `#:schema` line names, beside it, unless a file of that name is there
    let schema = path
        .parent()
        .unwrap_or_else(|| std::path::Path::new("."))
        .join(case::schema::SCHEMA_FILE);
    if schema.exists() {
        println!("left {} as it is", schema.display());
    } else {
        output::write_new_file(&schema, &case::schema::schema_text())?;
        println!(
            "wrote {} (TOML editors check the case against it)",
            schema.display()
        );
    }
    Ok(())
}

/// `--force` as the output layer's permission.
fn overwrite(force: bool) -> report::Overwrite {
    if force {
        report::Overwrite::Force
    } else {
        report::Overwrite::OwnOnly
    }
}

fn run(cli: Cli) -> Result<(), Error> {
    match cli.command {
        Command::Analyze { model, json } => {
            let model = model_file::ModelFile::read(&model)?;
            let report = analyze::analyze(&model)?;
            if json {
                print_json(&report)?;
            } else {
                print!("{}", analyze::summary(&report));
            }
            Ok(())
        }
        Command::Fit {
            case,
            out,
            force,
            json,
        } => {
            let overwrite = overwrite(force);
            let case = load_case(case.as_deref())?;
            let outcome = pipeline::plant::vehicle::fit::run_fit(&case)?;
            let dir = output::out_dir(out, &case.name, overwrite)?;
            let text = output::write_fit(&dir, &outcome)?;
            if json {
                println!("{text}");
            } else {
                print!("{}", pipeline::plant::vehicle::fit::summary(&outcome));
                println!("wrote {}", dir.display());
            }
            Ok(())
        }
        Command::Design {
            case: arg,
            out,
            force,
            json,
        } => {
            let overwrite = overwrite(force);
            let case = load_case(arg.as_deref())?;
            let designed =
                law::design_case(&case).map_err(|e| naming_case_file(arg.as_deref(), e))?;
            let dir = output::out_dir(out, &case.name, overwrite)?;
            let text = output::write_design(&dir, &designed)?;
            let d = &designed.design;
            if json {
                println!("{text}");
            } else {
                print!("{}", design::summary(d));
                if let Some(front) = designed.plant.as_ts() {
                    println!(
                        "premise: {}",
                        pipeline::plant::ts::report::premise_statement(front, d)
                    );
                }
                let authority = design::loop_authority(d);
                let line = design::authority_line(&authority);
                if authority.negligible {
                    println!("WARNING: {line}");
                } else {
                    println!("{line}");
                }
                if let Some(b) = &d.bank {
                    println!(
                        "bank: {} hypotheses, thresholds {:?} from {} fault-free runs; the switched loop that runs is {}",
                        b.bank.hypotheses.len(),
                        b.thresholds,
                        b.calibration_runs,
                        if b.dwell_certified { "certified" } else { "NOT certified over the operating range" }
                    );
                }
                println!("wrote {}", dir.join("design.json").display());
            }
            if d.certificate.verified {
                Ok(())
            } else {
                Err(Error::Failed("the FTC closed loop is NOT verified by the certificate (design.json written for inspection)".into()))
            }
        }
        Command::Synth(cmd) => synth(cmd),
        Command::Sweep(args) => sweep(args),
        Command::Bench {
            json,
            campaign_runs,
        } => {
            let r = bench::run(campaign_runs)?;
            if json {
                print_json(&r)?;
            } else {
                println!("{}", r.line());
            }
            Ok(())
        }
        Command::Campaign {
            action: Some(CampaignAction::Merge { inputs, out, force }),
            ..
        } => {
            let overwrite = overwrite(force);
            let merged = campaign::merge(campaign::read_shards(&inputs)?)?;
            let dir = out
                .or_else(|| inputs.first().filter(|p| p.is_dir()).cloned())
                .unwrap_or_else(|| PathBuf::from("."));
            let dir = output::out_dir(Some(dir), "", overwrite)?;
            output::write_campaign(&dir, &merged)?;
            println!(
                "merged {} runs into {}",
                merged.records.len(),
                dir.display()
            );
            println!("pass: {}", campaign::pass_rate_line(&merged));
            Ok(())
        }
        Command::Campaign {
            case: arg,
            runs,
            seed,
            threads,
            shard,
            out,
            force,
            action: None,
        } => {
            let overwrite = overwrite(force);
            let case = load_case(arg.as_deref())?;
            let shard_km = shard
                .as_deref()
                .map(campaign::parse_shard)
                .transpose()?
                .unwrap_or((0, 1));
            // the plant's front end first: its campaign's runs and seed are the defaults, and a
            // shard without runs is refused before the design
            let plant = pipeline::plant::Plant::front_end(&case)
                .map_err(|e| naming_case_file(arg.as_deref(), e))?;
            let plan = campaign::plan(&case, &plant);
            let runs = runs.unwrap_or(plan.runs);
            let seed = seed.unwrap_or(plan.seed);
            campaign::shard_runs(runs, shard_km)?;
            let designed =
                law::design_on(&case, plant).map_err(|e| naming_case_file(arg.as_deref(), e))?;
            let c = campaign::run_campaign(
                &case,
                &designed,
                runs,
                seed,
                shard_km,
                threads.unwrap_or(0),
                &Console::new(),
            )?;
            let (result, seconds) = (&c.result, c.seconds);
            let dir = output::out_dir(out, &format!("{}/campaign", case.name), overwrite)?;
            if shard.is_some() {
                let path = output::write_shard(&dir, result)?;
                println!(
                    "shard {}/{}: {} runs in {seconds:.2} s → {}",
                    shard_km.0,
                    shard_km.1,
                    result.records.len(),
                    path.display()
                );
            } else {
                output::write_campaign(&dir, result)?;
                println!(
                    "campaign: {runs} runs in {seconds:.2} s ({:.0} runs/s, {} threads) → {}",
                    runs as f64 / seconds.max(1e-9),
                    c.threads,
                    dir.display()
                );
                print_campaign(result);
            }
            Ok(())
        }
        Command::Run {
            case: arg,
            out,
            force,
        } => {
            let overwrite = overwrite(force);
            let case = load_case(arg.as_deref())?;
            let target = out.unwrap_or_else(|| std::path::Path::new("tsftc-out").join(&case.name));
            // refuse a target that is not tsftc's before any work
            report::check_ownership(&target, overwrite)?;
            let console = Console::new();
            let r = run::run(&case, &console).map_err(|e| naming_case_file(arg.as_deref(), e))?;
            let t0 = std::time::Instant::now();
            output::write_run(&target, overwrite, &r)?;
            stage_line(
                "report",
                &format!("{}", target.join("report.html").display()),
                t0.elapsed().as_secs_f64(),
            );
            print_verdict(&r);
            if !r.pipeline.designed.design.certificate.verified {
                return Err(Error::Failed(format!(
                    "the FTC closed loop of '{}' is NOT verified (report written to {})",
                    case.name,
                    target.display()
                )));
            }
            // the FTC runs of the nominal scenario judged by the case's own pass criteria
            let failed: Vec<String> = ["ftc_faults", "ftc_faultfree"]
                .iter()
                .filter_map(|run| {
                    let f = r.summary.failed_criteria.get(*run)?;
                    (!f.is_empty()).then(|| format!("{run}: {}", f.join(", ")))
                })
                .collect();
            if failed.is_empty() {
                Ok(())
            } else {
                Err(Error::Failed(format!(
                    "the FTC runs of '{}' fail the case's pass criteria on its own scenario — {} (report written to {})",
                    case.name,
                    failed.join("; "),
                    target.display()
                )))
            }
        }
        Command::Cases { write, schema, to } => cases(write, schema, to),
        Command::Simulate {
            case,
            out,
            json,
            replay: Some(index),
            seed,
            design,
            force,
            ..
        } => {
            let overwrite = overwrite(force);
            if let Some(path) = design {
                return Err(Error::Input(format!(
                    "--replay re-designs from the case, as the campaign did; --design {} is not used with it",
                    path.display()
                )));
            }
            let case = load_case(case.as_deref())?;
            let designed = law::design_case(&case)?;
            let r = campaign::replay(&case, &designed, index, seed)?;
            let dir = output::out_dir(out, &format!("{}/replay-{index}", case.name), overwrite)?;
            let text = output::write_replay(&dir, &r, &designed.plant.signals(&case))?;
            if json {
                println!("{text}");
            } else {
                let passes: Vec<String> = r
                    .record
                    .loops
                    .iter()
                    .map(|(name, o)| format!("{name} {}", if o.pass { "pass" } else { "FAIL" }))
                    .collect();
                println!(
                    "replayed run {index} (seed {}) into {}: {}",
                    r.seed,
                    dir.display(),
                    passes.join(", ")
                );
            }
            Ok(())
        }
        Command::Simulate {
            case,
            design,
            out,
            json,
            replay: None,
            plant_differs,
            force,
            ..
        } => {
            let overwrite = overwrite(force);
            let case = load_case(case.as_deref())?;
            let (designed, mismatch) = match design {
                Some(path) => {
                    let stored = design::read_design_file(&path)?;
                    law::with_stored_design(
                        &case,
                        stored,
                        &path.display().to_string(),
                        plant_differs,
                    )?
                }
                None => (law::design_case(&case)?, None),
            };
            let mut outcome = simulate::simulate(&case, &designed)?;
            outcome.set_design_mismatch(mismatch);
            if let Some(what) = &outcome.design_mismatch {
                eprintln!("tsftc: warning: the design was made for another plant: {what}");
            }
            let dir = output::out_dir(out, &case.name, overwrite)?;
            let text = output::write_simulation(&dir, &case, &designed, &outcome)?;
            if json {
                println!("{text}");
            } else {
                print!("{}", simulate::summary(&outcome));
                let authority = design::loop_authority(&designed.design);
                if authority.negligible {
                    println!("WARNING: {}", design::authority_line(&authority));
                }
                println!("wrote {}", dir.display());
            }
            Ok(())
        }
        Command::Verify { design, json } => {
            let stored = design::read_design_file(&design)?;
            let cert = design::verify(&stored)?;
            if json {
                print_json(&cert)?;
            } else {
                println!(
                    "certificate of {}: η = {:.4}, worst re-evaluated eigenvalue {:.3e}, min eig P {:.3e}: {}",
                    design.display(),
                    cert.eta,
                    cert.worst_eigenvalue,
                    cert.min_eig_p,
                    if cert.verified { "verified on the T–S model" } else { "NOT verified" }
                );
            }
            if cert.verified {
                Ok(())
            } else {
                Err(Error::Failed(format!(
                    "{}: certificate not verified",
                    design.display()
                )))
            }
        }
    }
}

/// The campaign's pass rates, its void criteria, each loop's worst failing run with the command
/// that replays it, and a bank's diagnosis.
fn print_campaign(result: &campaign::ShardFile) {
    println!("pass: {}", campaign::pass_rate_line(result));
    for v in &result.settings.void_criteria {
        println!("void: {} for {}: {}", v.criterion, v.law, v.reason);
    }
    let s = campaign::summary(result);
    if let Some(worst) = s["worst_failing"].as_object() {
        for (name, w) in worst {
            if let Some(cmd) = w["replay"].as_str() {
                println!("worst failing {name}: run {} — {cmd}", w["index"]);
            }
        }
    }
    let d = &s["diagnosis"];
    if !d.is_null() {
        let pct = |v: &serde_json::Value| {
            v.as_f64()
                .map_or("n/a".to_string(), |x| format!("{:.1} %", 100.0 * x))
        };
        println!(
            "diagnosis: isolation {} (faults ≥ {}; gyros {}), false isolation {} of fault-free runs, median isolation delay {} (bias ≥ {})",
            pct(&d["isolation_rate"]),
            d["criterion_size"],
            pct(&d["isolation_rate_gyro"]),
            pct(&d["false_isolation_rate"]),
            d["median_isolation_delay_s"]
                .as_f64()
                .map_or("n/a (no fault isolated)".to_string(), |x| format!("{x:.3} s")),
            d["criterion_size"]
        );
    }
}

/// After `run`: the headline, the gain with its authority, the budget in physical units and the
/// campaign's runs inside it.
fn print_verdict(r: &run::RunReport) {
    let s = &r.summary;
    let d = &r.pipeline.designed.design;
    println!(
        "{}: {}",
        if s.headline.green {
            "VERDICT"
        } else {
            "VERDICT (red)"
        },
        s.headline.text
    );
    let authority = design::loop_authority(d);
    let gains: Vec<String> = d
        .controller
        .k
        .iter()
        .map(|k| {
            format!(
                "{:?}",
                k.iter()
                    .map(|v| (v * 1e4).round() / 1e4)
                    .collect::<Vec<_>>()
            )
        })
        .collect();
    println!(
        "controller: K = {} ({})",
        gains.join(", "),
        design::authority_line(&authority)
    );
    if let Some(b) = &d.certified_budget {
        println!(
            "budget: |δ_d| ≤ {:.4} rad and |d| ≤ {:.3} {} ({:.0} % of the nominal inputs){}",
            b.steer_rad,
            b.disturbance,
            b.disturbance_unit,
            100.0 * b.scale_of_nominal,
            if b.amplitude.verified {
                ""
            } else {
                ": NOT certified"
            }
        );
    }
    if let Some(c) = &r.pipeline.campaign {
        let b = campaign::budget_counts(&c.result);
        if !b.is_null() {
            println!(
                "campaign inside the budget: {} runs ({} failing), outside: {}",
                b["inside"]["runs"], b["failures_inside"], b["outside"]["runs"]
            );
        }
        print_campaign(&c.result);
    }
}

/// Rust ignores SIGPIPE, so a `println!` into a closed pipe (`tsftc cases --schema | head`)
/// panics; the default action ends the process quietly, as every Unix filter does.
#[cfg(unix)]
fn default_sigpipe() {
    // SAFETY: called first in main, before any thread exists; SIG_DFL is a valid handler.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn default_sigpipe() {}

fn main() {
    default_sigpipe();
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("tsftc: error: {e}");
        std::process::exit(if e.is_bad_input() { 2 } else { 1 });
    }
}

#[cfg(test)]
mod tests {
    /// The CLI's option defaults are the library's.
    #[test]
    fn cli_defaults_are_the_library_defaults() {
        use clap::Parser;
        let cli = super::Cli::parse_from(["tsftc", "synth", "observer", "m.json"]);
        let super::Command::Synth(super::SynthCommand::Observer {
            structure,
            variant,
            disk,
            weight_lambda,
            ..
        }) = cli.command
        else {
            panic!("not parsed as synth observer");
        };
        let lib = synth::observer::ObserverOptions::default();
        assert_eq!(
            pipeline::matrices::synth::parse_structure(&structure).unwrap(),
            lib.structure
        );
        assert_eq!(
            pipeline::matrices::synth::parse_variant(&variant).unwrap(),
            lib.variant
        );
        assert_eq!(
            pipeline::matrices::synth::parse_disk(&disk).unwrap(),
            lib.disk
        );
        assert_eq!(weight_lambda, lib.weight_lambda);
        let cli = super::Cli::parse_from(["tsftc", "synth", "controller", "m.json"]);
        let super::Command::Synth(super::SynthCommand::Controller {
            relaxation, decay, ..
        }) = cli.command
        else {
            panic!("not parsed as synth controller");
        };
        let lib = synth::controller::ControllerOptions::default();
        assert_eq!(
            pipeline::matrices::synth::parse_relaxation(&relaxation).unwrap(),
            lib.relaxation
        );
        assert_eq!(decay, lib.decay);
    }
}
