//! `tsftc bench`: medians of every stage on the embedded vehicle case, in one process.

use crate::case::Case;
use crate::plant::vehicle::fit::run_fit;
use crate::Error;
use serde::Serialize;
use sim::run::{simulate, Integrator, LoopSetup};
use sim::runtime::{Law, ObserverController};
use sim::trace::trace_columns;
use std::time::Instant;
use synth::certificate::LoopData;
use synth::controller::design_controller_robust;
use synth::descriptor::Plant;
use synth::observer::design_observer;

/// The JSON keys are a contract (seconds, medians).
#[derive(Serialize)]
pub struct BenchReport {
    /// Tyre fit (s).
    pub fit_s: f64,
    /// Observer LMI assembly (s).
    pub observer_build_s: f64,
    /// Observer design less its LMI assembly, wall time (s): the solves, the paper observer's
    /// two concurrent back-offs counted once, and the recovery of its matrices.
    pub observer_solve_s: f64,
    /// Controller synthesis (s).
    pub controller_s: f64,
    /// Both certificates (s), FTC and no FTC side by side as `tsftc design` solves them
    /// (`design::certify_both`; until stop 28 this timed the FTC certificate alone).
    pub certificate_s: f64,
    /// 20 s closed loop by RK4 at 1 kHz (s).
    pub simulate_20s_s: f64,
    /// Its right-hand-side evaluations.
    pub simulate_20s_rhs: usize,
    /// 20 s closed loop by DP45, campaign tolerances (s).
    pub simulate_20s_dp45_s: f64,
    /// Its right-hand-side evaluations.
    pub simulate_20s_dp45_rhs: usize,
    /// 80 000 chained vehicle derivatives with premise and weights, nothing else (s).
    pub rhs_floor_80000_s: f64,
    /// Runs of the timed campaign.
    pub campaign_runs: usize,
    /// Seconds per 1 000 campaign runs.
    pub campaign_1000_s: f64,
    /// Campaign runs per second.
    pub campaign_runs_per_s: f64,
    /// Mean right-hand-side evaluations of a campaign run (its four closed loops together).
    pub campaign_rhs_per_run: f64,
    /// The share of the campaign's evaluations spent in its held-noise runs (each 1 ms hold
    /// of the noise is at least one 4-stage step).
    pub campaign_noise_rhs_share: f64,
    /// The runs per second the campaign would reach on `threads` threads if every evaluation
    /// cost only the floor's (`rhs_floor_80000_s` / 80 000) and the threads scaled perfectly:
    /// an upper bound of `campaign_runs_per_s` at these evaluation counts.
    pub campaign_floor_runs_per_s: f64,
    /// Worker threads.
    pub threads: usize,
    /// The design over an operating range (`vehicle-afs`).
    pub range_design: RangeBench,
}

/// Medians of the stages of the `vehicle-afs` design (speed and friction range, performance
/// synthesis, certified budget) and its LMI counts.
#[derive(Serialize)]
pub struct RangeBench {
    /// Plant vertices (rules × speed corners).
    pub plant_vertices: usize,
    /// Observer LMIs.
    pub observer_lmis: usize,
    /// LMIs of one controller analysis (per candidate gain).
    pub controller_lmis: usize,
    /// Controller LMI solves (candidates of the gain search).
    pub controller_solves: usize,
    /// Certificate vertex LMIs per law.
    pub certificate_lmis: usize,
    /// Observer (s).
    pub observer_s: f64,
    /// Controller synthesis (s).
    pub controller_s: f64,
    /// Both certificates, side by side (s).
    pub certificate_s: f64,
    /// Certified budget (s).
    pub budget_s: f64,
    /// Observer beside controller, then both certificates (s): the design's wall time without
    /// fit and budget, max(observer, controller) + certificates.
    pub design_s: f64,
}

/// The part of 80 000 closed-loop right-hand sides no implementation avoids: the vehicle's
/// derivative (slip angles, magic-formula tyres) and the premise with two weight evaluations,
/// chained as in the loop, without observer, controller, signals or integrator.
fn transcendental_floor(vehicle: &vehicle::SingleTrack, ts: &tsmodel::TsModel) -> f64 {
    use tsmodel::PremiseMap;
    let rules = tsmodel::CompiledRules::new(&ts.rules);
    let mut mu = vec![0.0; rules.rules()];
    let (mut x, h) = ([0.01, 0.05], 2.5e-4);
    let t0 = Instant::now();
    for k in 0..80_000 {
        let steer = 0.04 * (1.5 * k as f64 * h).sin();
        let part = vehicle.state_part(&x);
        let mut u = 0.0;
        for _ in 0..2 {
            let xi = vehicle.premise_with(part, &x, &[steer + u]);
            if rules.weights_into(xi, &mut mu).is_err() {
                mu.iter_mut().for_each(|m| *m = 0.5);
            }
            u = -1e-3 * mu[0] * x[1];
        }
        let dx = vehicle.derivatives(std::hint::black_box(x), steer + u, 0.0);
        x = [x[0] + h * dx[0], x[1] + h * dx[1]];
    }
    std::hint::black_box(x);
    t0.elapsed().as_secs_f64()
}

impl BenchReport {
    /// The readable one-line summary.
    pub fn line(&self) -> String {
        let r = self;
        let head = format!(
            "fit {:.3} s | observer build {:.4} s, solve {:.4} s | controller {:.4} s | certificate {:.4} s | 20 s simulation RK4 1 kHz {:.4} s ({} rhs), DP45 rtol 1e-6 {:.4} s ({} rhs); floor of 80 000 rhs {:.4} s",
            r.fit_s, r.observer_build_s, r.observer_solve_s, r.controller_s, r.certificate_s, r.simulate_20s_s, r.simulate_20s_rhs, r.simulate_20s_dp45_s, r.simulate_20s_dp45_rhs, r.rhs_floor_80000_s,
        );
        // no campaign ran (--campaign-runs 0): its per-run figures are not numbers
        let campaign = if r.campaign_runs == 0 {
            "campaign skipped".to_string()
        } else {
            format!(
                "campaign of {} runs: {:.2} s per 1000 runs ({:.0} runs/s, {} threads; {:.0} rhs per run, {:.0} % in held noise; {:.0} runs/s if every rhs cost the floor's)",
                r.campaign_runs, r.campaign_1000_s, r.campaign_runs_per_s, r.threads, r.campaign_rhs_per_run, 100.0 * r.campaign_noise_rhs_share, r.campaign_floor_runs_per_s,
            )
        };
        let range = format!(
            "vehicle-afs ({} plant vertices): observer {:.4} s ({} LMIs), controller {:.4} s ({} solves of {} LMIs), certificates {:.4} s ({} vertices per law), design {:.4} s, budget {:.2} s",
            r.range_design.plant_vertices, r.range_design.observer_s, r.range_design.observer_lmis, r.range_design.controller_s, r.range_design.controller_solves, r.range_design.controller_lmis, r.range_design.certificate_s, r.range_design.certificate_lmis, r.range_design.design_s, r.range_design.budget_s
        );
        format!("{head} | {campaign} | {range}")
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Times every stage on the embedded paper case (medians of repeats) and a campaign of
/// `campaign_runs` runs (0 skips it).
///
/// # Errors
/// The first stage that fails.
pub fn run(campaign_runs: usize) -> Result<BenchReport, Error> {
    let case = Case::load(None)?;
    let mut fits = Vec::new();
    let mut fit = None;
    for _ in 0..3 {
        let f = run_fit(&case)?;
        fits.push(f.report.fit_seconds);
        fit = Some(f);
    }
    let fit = fit.expect("three fits ran");
    let plant = Plant::from_ts(&fit.ts.fitted, &fit.ts.uncertain_vertices)?;
    let (mut ob, mut os, mut ct, mut ce) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut last = None;
    for _ in 0..5 {
        let started = Instant::now();
        let obs = design_observer(&plant, &case.observer)?;
        ob.push(obs.lmi.build_seconds);
        // wall time: the paper observer's back-offs run two at once, so the sum of its solves'
        // seconds (`lmi.solve_seconds`) is not the time it takes
        os.push((started.elapsed().as_secs_f64() - obs.lmi.build_seconds).max(0.0));
        let t0 = Instant::now();
        let ctl = design_controller_robust(
            &plant.a,
            &plant.b,
            &fit.ts.uncertain_vertices,
            &plant.c,
            &case.controller,
        )?;
        ct.push(t0.elapsed().as_secs_f64());
        let data = LoopData {
            plant: plant.clone(),
            tm: obs.m.iter().map(|m| &obs.t * m).collect(),
            t_ibar: &obs.t * &obs.i_bar,
            k: ctl.k.clone(),
            premise_measured: false,
            rule_outputs: None,
        };
        // both laws, side by side, as `tsftc design` solves them
        let t0 = Instant::now();
        let (ftc, no_ftc) = crate::design::certify_both(&data, case.certificate.margin);
        ce.push(t0.elapsed().as_secs_f64());
        ftc?;
        no_ftc?;
        last = Some((obs, ctl));
    }
    let (obs, ctl) = last.expect("five designs ran");
    let ts = &fit.ts.fitted;
    let scenario = case
        .scenario()
        .compile(ts.n(), ts.m(), ts.nd(), ts.s())
        .map_err(|e| Error::Failed(e.to_string()))?;
    let vehicle = crate::plant::vehicle::Vehicle { fit: fit.clone() };
    let columns = trace_columns(&vehicle.signals(&case), ts.r());
    let plant_nl = crate::plant::vehicle::VehicleDynamics(&fit.vehicle);
    // One 20 s run with dense (1 kHz) traces, timed including the trace; `repeats` for a median.
    let time_simulation = |integrator: Integrator, repeats: usize| {
        let (mut times, mut rhs) = (Vec::new(), 0);
        for _ in 0..repeats {
            let runtime = ObserverController::new(
                &crate::design::designed_law(&obs, &ctl),
                &ts.rules,
                &ts.df,
                Law::Ftc,
            )
            .map_err(|e| Error::Failed(e.to_string()))?;
            let setup = LoopSetup {
                plant: &plant_nl,
                premise: &fit.vehicle,
                rules: &ts.rules,
                c: &ts.c,
                rule_c: None,
                df: &ts.df,
                runtime,
                scenario: &scenario,
                with_faults: true,
            };
            let t0 = Instant::now();
            let trace = simulate(setup, integrator, columns.clone())
                .map_err(|e| Error::Failed(e.to_string()))?;
            times.push(t0.elapsed().as_secs_f64());
            rhs = trace.stats.rhs_evaluations;
        }
        Ok::<_, Error>((median(times), rhs))
    };
    let (simulate_rk4_s, simulate_rk4_rhs) = time_simulation(Integrator::Rk4, 11)?;
    let rhs_floor_s = median(
        (0..11)
            .map(|_| transcendental_floor(&fit.vehicle, ts))
            .collect(),
    );
    let (simulate_dp45_s, simulate_dp45_rhs) = time_simulation(
        Integrator::Dp45 {
            rtol: case.campaign.rtol,
            atol: case.campaign.atol,
            sample: case.campaign.sample,
        },
        51,
    )?;
    let (campaign_s, records) = if campaign_runs > 0 {
        let designed = crate::law::design_case(&case)?;
        let t0 = Instant::now();
        let c = crate::campaign::run_campaign(
            &case,
            &designed,
            campaign_runs,
            case.campaign.seed,
            (0, 1),
            0,
            &crate::Silent,
        )?;
        (t0.elapsed().as_secs_f64(), c.result.records)
    } else {
        (f64::NAN, Vec::new())
    };
    let rhs_total: usize = records.iter().map(|r| r.rhs_evaluations).sum();
    let rhs_noise: usize = records
        .iter()
        .filter(|r| r.fault == crate::case::campaign::FaultKind::Noise)
        .map(|r| r.rhs_evaluations)
        .sum();
    let campaign_rhs_per_run = rhs_total as f64 / campaign_runs as f64;
    let threads = rayon::current_num_threads();
    let afs = Case::load(Some("vehicle-afs"))?;
    let mut runs = Vec::new();
    for _ in 0..3 {
        runs.push(crate::law::design_case(&afs)?.design);
    }
    let med = |f: &dyn Fn(&crate::design::DesignFile) -> f64| median(runs.iter().map(f).collect());
    let last = runs.last().expect("three designs ran");
    let range_design = RangeBench {
        plant_vertices: last.lmi_counts.plant_vertices,
        observer_lmis: last.lmi_counts.observer,
        controller_lmis: last.lmi_counts.controller,
        controller_solves: last.controller.solves,
        certificate_lmis: last.lmi_counts.certificate,
        observer_s: med(&|d| d.timings.observer_s),
        controller_s: med(&|d| d.timings.controller_s),
        certificate_s: med(&|d| d.timings.certificate_s),
        budget_s: med(&|d| d.timings.budget_s),
        // the observer runs beside the controller (`design::design_back_end`)
        design_s: med(&|d| {
            d.timings.observer_s.max(d.timings.controller_s) + d.timings.certificate_s
        }),
    };
    let r = BenchReport {
        range_design,
        fit_s: median(fits),
        observer_build_s: median(ob),
        observer_solve_s: median(os),
        controller_s: median(ct),
        certificate_s: median(ce),
        simulate_20s_s: simulate_rk4_s,
        simulate_20s_rhs: simulate_rk4_rhs,
        simulate_20s_dp45_s: simulate_dp45_s,
        simulate_20s_dp45_rhs: simulate_dp45_rhs,
        rhs_floor_80000_s: rhs_floor_s,
        campaign_runs,
        campaign_1000_s: campaign_s * 1000.0 / campaign_runs as f64,
        campaign_runs_per_s: campaign_runs as f64 / campaign_s,
        campaign_rhs_per_run,
        campaign_noise_rhs_share: rhs_noise as f64 / rhs_total as f64,
        campaign_floor_runs_per_s: threads as f64 / (campaign_rhs_per_run * rhs_floor_s / 80_000.0),
        threads,
    };
    Ok(r)
}
