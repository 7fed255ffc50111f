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
use pipeline::output;
use pipeline::Error;
use pipeline::{analyze, bench, campaign, case, design, fit, model_file, run, simulate, ts_case};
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
    /// Allow --out to replace or write into an existing directory that tsftc did not write
    /// (never a regular file).
    #[arg(long, global = true)]
    force: bool,
}

#[derive(Subcommand)]
enum Command {
    /// The whole pipeline on a case: fit, observer, controller, certificate, simulations, report.
    Run {
        /// Case file (TOML) or the name of an embedded case (default: vehicle-paper).
        case: Option<String>,
        /// Output directory (default ./tsftc-out/<case-name>/); replaced atomically.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// List the embedded cases, or write one out as a starting point.
    Cases {
        /// Write this embedded case as TOML.
        #[arg(long)]
        write: Option<String>,
        /// Where to write it (default ./NAME.toml).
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
}

/// `tsftc sweep`: everything is checked before the first solve, so bad input costs nothing.
fn sweep(args: SweepArgs, overwrite: report::Overwrite) -> Result<(), Error> {
    use pipeline::sweep;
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
    sweep::write(&dir, &result)?;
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

/// `tsftc campaign` of a case with `[bank]` (issue 14): the bank in the loop, diagnosis metrics.
fn esc_campaign(
    case: &case::Case,
    runs: usize,
    seed: u64,
    threads: Option<usize>,
    sharded: bool,
    out: Option<PathBuf>,
    overwrite: report::Overwrite,
) -> Result<(), Error> {
    if sharded {
        return Err(Error::Input(format!(
            "case '{}': a [bank] campaign does not run as shards (--shard)",
            case.name
        )));
    }
    let started = std::time::Instant::now();
    let c = pipeline::esc::run_campaign(case, runs, seed, threads.unwrap_or(0), &Console::new())?;
    let seconds = started.elapsed().as_secs_f64();
    let dir = output::out_dir(out, &format!("{}/campaign", case.name), overwrite)?;
    output::write_esc_campaign(&dir, &c)?;
    let s = pipeline::esc::summary(&c);
    let pct = |v: &serde_json::Value| {
        v.as_f64()
            .map_or("n/a".to_string(), |x| format!("{:.1} %", 100.0 * x))
    };
    let d = &s["diagnosis"];
    println!(
        "campaign: {runs} runs (bank in the loop) in {seconds:.2} s → {}",
        dir.display()
    );
    println!(
        "FTC pass: {} of all runs, {} of fault runs",
        pct(&s["ftc_pass_rate"]),
        pct(&s["ftc_pass_rate_with_faults"])
    );
    println!(
        "diagnosis: isolation {} (faults ≥ {}; gyros {}), false isolation {} of fault-free runs, median isolation delay {} s (bias ≥ {})",
        pct(&d["isolation_rate"]),
        d["criterion_size"],
        pct(&d["isolation_rate_gyro"]),
        pct(&d["false_isolation_rate"]),
        d["median_isolation_delay_s"]
            .as_f64()
            .map_or("n/a".to_string(), |x| format!("{x:.3}")),
        d["criterion_size"]
    );
    Ok(())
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
            let relaxation = pipeline::synth::parse_relaxation(&relaxation)?;
            let opts = synth::controller::ControllerOptions {
                relaxation,
                decay,
                max_decay,
                ..Default::default()
            };
            let out = pipeline::synth::controller(&m, &model.display().to_string(), &opts)?;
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
                structure: pipeline::synth::parse_structure(&structure)?,
                variant: pipeline::synth::parse_variant(&variant)?,
                disk: pipeline::synth::parse_disk(&disk)?,
                weight_lambda,
                ..Default::default()
            };
            let out = pipeline::synth::observer(&m, &model.display().to_string(), &opts)?;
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

fn cases(write: Option<String>, to: Option<PathBuf>) -> Result<(), Error> {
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
    output::write_case_file(&path, &text)?;
    println!("wrote {}", path.display());
    Ok(())
}

fn run(cli: Cli) -> Result<(), Error> {
    let overwrite = if cli.force {
        report::Overwrite::Force
    } else {
        report::Overwrite::OwnOnly
    };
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
        Command::Fit { case, out, json } => {
            let case = load_case(case.as_deref())?;
            let outcome = fit::run_fit(&case)?;
            let dir = output::out_dir(out, &case.name, overwrite)?;
            let text = output::write_fit(&dir, &outcome)?;
            if json {
                println!("{text}");
            } else {
                print!("{}", fit::summary(&outcome));
                println!("wrote {}", dir.display());
            }
            Ok(())
        }
        Command::Design {
            case: arg,
            out,
            json,
        } => {
            let case = load_case(arg.as_deref())?;
            if case.ts.is_some() {
                return ts_design(&case, out, json, overwrite)
                    .map_err(|e| naming_case_file(arg.as_deref(), e));
            }
            let outcome =
                design::run_design(&case).map_err(|e| naming_case_file(arg.as_deref(), e))?;
            let dir = output::out_dir(out, &case.name, overwrite)?;
            let text = output::write_design(&dir, &outcome)?;
            if json {
                println!("{text}");
            } else {
                print!("{}", design::summary(&outcome.design));
                let authority = simulate::loop_authority(&outcome.design);
                let line = simulate::authority_line(&authority);
                if authority.negligible {
                    println!("WARNING: {line}");
                } else {
                    println!("{line}");
                }
                println!("wrote {}", dir.join("design.json").display());
            }
            if outcome.design.certificate.verified {
                Ok(())
            } else {
                Err(Error::Failed("the FTC closed loop is NOT verified by the certificate (design.json written for inspection)".into()))
            }
        }
        Command::Synth(cmd) => synth(cmd),
        Command::Sweep(args) => sweep(args, overwrite),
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
            action: Some(CampaignAction::Merge { inputs, out }),
            ..
        } => {
            let shards = ts_case::read_campaign_shards(&inputs)?;
            let dir = out
                .or_else(|| inputs.first().filter(|p| p.is_dir()).cloned())
                .unwrap_or_else(|| PathBuf::from("."));
            let (runs, pass) = match shards {
                ts_case::CampaignShards::Vehicle(shards) => {
                    let merged = campaign::merge(shards)?;
                    let dir = output::out_dir(Some(dir.clone()), "", overwrite)?;
                    output::write_campaign(&dir, &merged)?;
                    (merged.records.len(), campaign::pass_rate_line(&merged))
                }
                ts_case::CampaignShards::Ts(shards) => {
                    let merged = ts_case::merge_ts(shards)?;
                    let dir = output::out_dir(Some(dir.clone()), "", overwrite)?;
                    output::write_ts_campaign(&dir, &merged)?;
                    (merged.records.len(), ts_case::pass_rate_line(&merged))
                }
            };
            println!("merged {runs} runs into {}", dir.display());
            println!("pass: {pass}");
            Ok(())
        }
        Command::Campaign {
            case,
            runs,
            seed,
            threads,
            shard,
            out,
            action: None,
        } => {
            let case = load_case(case.as_deref())?;
            if case.ts.is_some() {
                return ts_campaign(&case, runs, seed, threads, shard, out, overwrite);
            }
            let runs = runs.unwrap_or(case.campaign.runs);
            let seed = seed.unwrap_or(case.campaign.seed);
            if case.bank.is_some() {
                return esc_campaign(&case, runs, seed, threads, shard.is_some(), out, overwrite);
            }
            let shard_km = shard
                .as_deref()
                .map(campaign::parse_shard)
                .transpose()?
                .unwrap_or((0, 1));
            let c = campaign::run_case_campaign(
                &case,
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
                println!("pass: {}", campaign::pass_rate_line(result));
                for v in result.settings.iter().flat_map(|s| &s.void_criteria) {
                    println!("void: {} for {}: {}", v.criterion, v.law, v.reason);
                }
            }
            Ok(())
        }
        Command::Run { case: arg, out } => {
            let case = load_case(arg.as_deref())?;
            let target = out.unwrap_or_else(|| std::path::Path::new("tsftc-out").join(&case.name));
            // refuse a target that is not tsftc's before any work
            report::check_ownership(&target, overwrite)?;
            let console = Console::new();
            if case.ts.is_some() {
                return ts_run(&case, &target, overwrite, &console)
                    .map_err(|e| naming_case_file(arg.as_deref(), e));
            }
            let r = run::run(&case, &console).map_err(|e| naming_case_file(arg.as_deref(), e))?;
            let t0 = std::time::Instant::now();
            output::write_run(&target, overwrite, &r)?;
            stage_line(
                "report",
                &format!("{}", target.join("report.html").display()),
                t0.elapsed().as_secs_f64(),
            );
            if r.pipeline.design.certificate.verified {
                Ok(())
            } else {
                Err(Error::Failed(format!(
                    "the FTC closed loop of '{}' is NOT verified (report written to {})",
                    case.name,
                    target.display()
                )))
            }
        }
        Command::Cases { write, to } => cases(write, to),
        Command::Simulate {
            case,
            out,
            json,
            replay: Some(index),
            seed,
            design,
            ..
        } => {
            if let Some(path) = design {
                return Err(Error::Input(format!(
                    "--replay re-designs from the case, as the campaign did; --design {} is not used with it",
                    path.display()
                )));
            }
            let case = load_case(case.as_deref())?;
            if case.ts.is_some() {
                return ts_replay(&case, index, seed, out, json, overwrite);
            }
            let seed = seed.unwrap_or(case.campaign.seed);
            let (record, traces) = campaign::replay(&case, index, seed)?;
            let dir = output::out_dir(out, &format!("{}/replay-{index}", case.name), overwrite)?;
            let text = output::write_replay(&dir, &record, &traces)?;
            if json {
                println!("{text}");
            } else {
                println!("replayed run {index} (seed {seed}) into {}", dir.display());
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
            ..
        } => {
            let case = load_case(case.as_deref())?;
            if case.ts.is_some() {
                return ts_simulate(&case, design, out, json, plant_differs, overwrite);
            }
            let (fit, design, mismatch) = match design {
                Some(path) => {
                    let stored = design::read_design_file(&path)?;
                    let fit = fit::run_fit(&case)?;
                    let mismatch = simulate::design_mismatch(&stored, &fit)?;
                    if let (Some(what), false) = (&mismatch, plant_differs) {
                        return Err(Error::Input(format!(
                            "{}: made for another plant than case '{}' (design for '{}'): {what}; pass --plant-differs if that is the point",
                            path.display(),
                            case.name,
                            stored.case
                        )));
                    }
                    (fit, stored, mismatch)
                }
                None => {
                    let o = design::run_design(&case)?;
                    (o.fit, o.design, None)
                }
            };
            let mut outcome = simulate::run_all(
                &case,
                &design,
                &fit.vehicle,
                &fit.ts.fitted,
                &case.scenario(),
            )?;
            outcome.set_design_mismatch(mismatch);
            pipeline::esc::attach(&case, &fit, &design, &mut outcome)?;
            if let Some(what) = &outcome.design_mismatch {
                eprintln!("tsftc: warning: the design was made for another plant: {what}");
            }
            let dir = output::out_dir(out, &case.name, overwrite)?;
            let text = output::write_simulation(&dir, &case, &fit, &outcome)?;
            if json {
                println!("{text}");
            } else {
                print!("{}", simulate::summary(&outcome));
                let authority = simulate::loop_authority(&design);
                if authority.negligible {
                    println!("WARNING: {}", simulate::authority_line(&authority));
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

/// `tsftc design` on a `[ts]` case.
fn ts_design(
    case: &case::Case,
    out: Option<PathBuf>,
    json: bool,
    overwrite: report::Overwrite,
) -> Result<(), Error> {
    let outcome = ts_case::run_ts_design(case)?;
    let dir = output::out_dir(out, &case.name, overwrite)?;
    let text = output::write_ts_design(&dir, &outcome)?;
    if json {
        println!("{text}");
    } else {
        print!("{}", design::summary(&outcome.design));
        println!(
            "premise: {}",
            ts_case::premise_statement(&outcome.front, &outcome.design)
        );
        println!("wrote {}", dir.join("design.json").display());
    }
    if outcome.design.certificate.verified {
        Ok(())
    } else {
        Err(Error::Failed("the FTC closed loop is NOT verified by the certificate (design.json written for inspection)".into()))
    }
}

/// `tsftc simulate` on a `[ts]` case.
fn ts_simulate(
    case: &case::Case,
    design_path: Option<PathBuf>,
    out: Option<PathBuf>,
    json: bool,
    plant_differs: bool,
    overwrite: report::Overwrite,
) -> Result<(), Error> {
    let front = ts_case::front_end(case)?;
    let (design, mismatch) = match design_path {
        Some(path) => {
            let stored = design::read_design_file(&path)?;
            let origin = path.display().to_string();
            let mismatch =
                ts_case::stored_design_for(case, &front, &stored, &origin, plant_differs)?;
            (stored, mismatch)
        }
        None => (ts_case::run_ts_design(case)?.design, None),
    };
    let mut outcome = ts_case::simulate_ts(case, &design, &front)?;
    outcome.design_mismatch = mismatch;
    if let Some(what) = &outcome.design_mismatch {
        eprintln!("tsftc: warning: the design was made for another plant: {what}");
    }
    let dir = output::out_dir(out, &case.name, overwrite)?;
    let text = output::write_ts_simulation(&dir, case, &outcome, &front.section, front.model.s())?;
    if json {
        println!("{text}");
    } else {
        print!("{}", ts_case::sim_summary(&outcome, &front.section));
        println!("wrote {}", dir.display());
    }
    Ok(())
}

/// `tsftc campaign` on a `[ts]` case: the whole campaign, or with `--shard K/M` one shard file.
fn ts_campaign(
    case: &case::Case,
    runs: Option<usize>,
    seed: Option<u64>,
    threads: Option<usize>,
    shard: Option<String>,
    out: Option<PathBuf>,
    overwrite: report::Overwrite,
) -> Result<(), Error> {
    let shard_km = shard
        .as_deref()
        .map(campaign::parse_shard)
        .transpose()?
        .unwrap_or((0, 1));
    // a shard without runs is refused before the design
    ts_case::shard_runs(case, ts_case::ts_campaign_runs(case, runs), shard_km)?;
    let d = ts_case::run_ts_design(case)?;
    let c = ts_case::run_ts_campaign(
        case,
        &d.design,
        &d.front,
        runs,
        seed,
        shard_km,
        threads.unwrap_or(0),
        &Console::new(),
    )?;
    let dir = output::out_dir(out, &format!("{}/campaign", case.name), overwrite)?;
    if shard.is_some() {
        let path = output::write_ts_shard(&dir, &c)?;
        println!(
            "shard {}/{}: {} runs in {:.2} s → {}",
            shard_km.0,
            shard_km.1,
            c.records.len(),
            c.seconds,
            path.display()
        );
        return Ok(());
    }
    output::write_ts_campaign(&dir, &c)?;
    println!(
        "campaign: {} runs in {:.2} s → {}",
        c.records.len(),
        c.seconds,
        dir.display()
    );
    println!("pass: {}", ts_case::pass_rate_line(&c));
    Ok(())
}

/// `tsftc simulate --replay N` on a `[ts]` case: run N of its campaign again, with traces.
fn ts_replay(
    case: &case::Case,
    index: usize,
    seed: Option<u64>,
    out: Option<PathBuf>,
    json: bool,
    overwrite: report::Overwrite,
) -> Result<(), Error> {
    let d = ts_case::run_ts_design(case)?;
    let r = ts_case::replay_ts_run(case, &d.design, &d.front, index, seed)?;
    let dir = output::out_dir(out, &format!("{}/replay-{index}", case.name), overwrite)?;
    let text = output::write_ts_replay(&dir, &r, &d.front.section)?;
    if json {
        println!("{text}");
    } else {
        let passes: Vec<String> = ts_case::CAMPAIGN_LAWS
            .iter()
            .map(|law| {
                format!(
                    "{law} {} (final ratio {:.3e})",
                    if r.record.pass[*law] { "pass" } else { "FAIL" },
                    r.record.final_ratio[*law]
                )
            })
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

/// `tsftc run` on a `[ts]` case.
fn ts_run(
    case: &case::Case,
    target: &std::path::Path,
    overwrite: report::Overwrite,
    console: &Console,
) -> Result<(), Error> {
    let r = ts_case::run(case, console)?;
    let t0 = std::time::Instant::now();
    output::write_ts_run(target, overwrite, &r)?;
    stage_line(
        "report",
        &format!("{}", target.join("report.html").display()),
        t0.elapsed().as_secs_f64(),
    );
    if r.pipeline.design.design.certificate.verified {
        Ok(())
    } else {
        Err(Error::Failed(format!(
            "the FTC closed loop of '{}' is NOT verified (report written to {})",
            case.name,
            target.display()
        )))
    }
}

fn main() {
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
            pipeline::synth::parse_structure(&structure).unwrap(),
            lib.structure
        );
        assert_eq!(
            pipeline::synth::parse_variant(&variant).unwrap(),
            lib.variant
        );
        assert_eq!(pipeline::synth::parse_disk(&disk).unwrap(), lib.disk);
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
            pipeline::synth::parse_relaxation(&relaxation).unwrap(),
            lib.relaxation
        );
        assert_eq!(decay, lib.decay);
    }
}
