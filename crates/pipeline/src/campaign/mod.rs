//! `tsftc campaign`: Monte Carlo robustness runs of a fixed design on drawn plants and scenarios,
//! for every plant and law alike. Run i draws its plant and scenario from (seed, i) alone
//! (`crate::plant::Plant::draw`), simulates the four loops of [`LoopRun::CAMPAIGN`] and keeps per
//! loop the plant's metrics and whether every criterion that judges it holds; so results depend
//! neither on the thread count nor on the shard split. [`replay`] runs exactly the loops of a
//! record again, with their traces.

pub mod figures;
pub mod record;
pub mod summary;

pub use figures::figures;
pub use record::{
    case_fingerprint, ftc_fault_coupling, merge, parse_shard, read_shards, shard_runs, unix_now,
    BudgetSummary, CampaignSettings, LoopOutcome, RunRecord, ShardFile, ShardTiming, VoidCriterion,
    DECOUPLING_TOLERANCE,
};
pub use summary::{budget_counts, pass_rate_line, pass_rates, replay_command, runs_csv, summary};

use crate::case::Case;
use crate::law::{self, Designed, LoopRun};
use crate::plant::Plant;
use crate::{Error, Progress};
use rayon::prelude::*;
use sim::run::{Integrator, Trace};
use std::collections::BTreeMap;

/// The campaign a case asks for: `[campaign]` for the vehicle, `[ts.campaign]` for a `[ts]`
/// case — its runs and seed, whether the case has the section (then `tsftc run` runs it), and
/// the integrator of its continuous loops.
pub struct CampaignPlan {
    /// Runs when `--runs` is not given.
    pub runs: usize,
    /// Seed when `--seed` is not given.
    pub seed: u64,
    /// The case has a campaign section.
    pub in_case: bool,
    /// The continuous loops' integrator (a bank's loops are sampled).
    pub integrator: Integrator,
    /// The distributions in force, as the summary states them.
    pub distributions: serde_json::Value,
}

/// The campaign plan of a case on its plant.
pub fn plan(case: &Case, plant: &Plant) -> CampaignPlan {
    match plant {
        Plant::Vehicle(_) => {
            let c = &case.campaign;
            CampaignPlan {
                runs: c.runs,
                seed: c.seed,
                in_case: case.campaign_section.is_some(),
                integrator: if c.integrator == crate::case::simulation::IntegratorChoice::Rk4 {
                    // reproduces `simulate` exactly (dense samples)
                    Integrator::Rk4
                } else {
                    Integrator::Dp45 {
                        rtol: c.rtol,
                        atol: c.atol,
                        sample: c.sample,
                    }
                },
                distributions: serde_json::to_value(c.clone().in_force(&case.vehicle, &case.tyre))
                    .unwrap_or_default(),
            }
        }
        Plant::Ts(front) => {
            let c = front.campaign_settings();
            CampaignPlan {
                runs: c.runs,
                seed: c.seed,
                in_case: front.section.campaign.is_some(),
                integrator: front.campaign_integrator(case),
                distributions: serde_json::to_value(&c).unwrap_or_default(),
            }
        }
    }
}

/// The settings every record of a campaign shares.
pub fn settings(case: &Case, designed: &Designed) -> CampaignSettings {
    let plant = &designed.plant;
    let criteria = plant.criteria(case);
    CampaignSettings {
        loops: LoopRun::CAMPAIGN
            .iter()
            .map(|r| r.name().to_string())
            .collect(),
        param_names: plant.param_names().iter().map(|s| s.to_string()).collect(),
        metric_names: plant.failed_metrics().into_keys().collect(),
        distributions: plan(case, plant).distributions,
        void_criteria: record::void_criteria(&designed.design, &criteria),
        criteria,
        certified_budget: designed
            .design
            .certified_budget
            .as_ref()
            .filter(|_| designed.design.bank.is_none())
            .map(|b| BudgetSummary::of(case, b)),
        bank: designed
            .design
            .bank
            .as_ref()
            .map(crate::law::bank::report::bank_json),
    }
}

/// Run `index` of the campaign with `seed`: its draw, the four loops of
/// [`LoopRun::CAMPAIGN`], their metrics and pass; with `keep_traces` also the traces of the
/// loops that simulated (named as the loops).
///
/// # Errors
/// [`Error::Input`] when the draw is invalid or its scenario does not fit; never for a loop
/// that diverges (it fails with infinite metrics).
pub fn run_one(
    case: &Case,
    designed: &Designed,
    index: usize,
    seed: u64,
    keep_traces: bool,
) -> Result<(RunRecord, Vec<(String, Trace)>), Error> {
    let plant = &designed.plant;
    let draw = plant.draw(case, index, seed)?;
    let scenario = law::compile(case, designed, &draw, &format!("campaign run {index}"))?;
    let integrator = plan(case, plant).integrator;
    let traces: Vec<(LoopRun, Option<Trace>)> = LoopRun::CAMPAIGN
        .iter()
        .map(|&run| {
            let trace = law::run_loop(case, designed, &draw, &scenario, run, integrator).ok();
            (run, trace)
        })
        .collect();
    let trace_of = |run: LoopRun| {
        traces
            .iter()
            .find(|(r, _)| *r == run)
            .and_then(|(_, t)| t.as_ref())
    };
    let reference = trace_of(LoopRun::FTC_FAULTFREE);
    let criteria = plant.criteria(case);
    let mut loops = BTreeMap::new();
    for (run, trace) in &traces {
        let metrics = match trace {
            Some(t) => plant.campaign_metrics(case, t, reference),
            None => plant.failed_metrics(),
        };
        let pass = criteria.iter().all(|c| {
            !run.judged(c.needs) || c.holds(metrics.get(&c.metric).copied().unwrap_or(f64::NAN))
        });
        loops.insert(run.name().to_string(), LoopOutcome { metrics, pass });
    }
    let ftc = &loops[LoopRun::FTC_FAULTS.name()].metrics;
    let ftc_severity = criteria
        .iter()
        .filter(|c| LoopRun::FTC_FAULTS.judged(c.needs))
        .map(|c| c.severity(ftc.get(&c.metric).copied().unwrap_or(f64::NAN)))
        .fold(0.0, f64::max);
    let diagnosis = designed
        .design
        .bank
        .as_ref()
        .map(|bank| match trace_of(LoopRun::FTC_FAULTS) {
            Some(t) => law::bank::diagnose(bank, &draw, true, t, &plant.signals(case)),
            None => law::bank::Diagnosis {
                fault_kind: format!("{:?}", draw.fault).to_lowercase(),
                ..Default::default()
            },
        });
    let record = RunRecord {
        index,
        stream_seed: plant.run_seed(seed, index),
        params: draw.params.clone(),
        fault: draw.fault,
        loops,
        ftc_severity,
        inside_budget: plant.inside_budget(case, &designed.design, &draw),
        rhs_evaluations: traces
            .iter()
            .filter_map(|(_, t)| t.as_ref().map(|t| t.stats.rhs_evaluations))
            .sum(),
        diagnosis,
    };
    let traces = if keep_traces {
        traces
            .into_iter()
            .filter_map(|(run, t)| t.map(|t| (run.name().to_string(), t)))
            .collect()
    } else {
        Vec::new()
    };
    Ok((record, traces))
}

/// A campaign as `tsftc campaign` runs it: the records, the wall seconds of the runs (the design
/// excluded) and the worker threads.
pub struct CampaignRun {
    /// The records (with their timing).
    pub result: ShardFile,
    /// Wall-clock seconds of the runs.
    pub seconds: f64,
    /// Worker threads used.
    pub threads: usize,
}

/// Runs the runs of shard `(K, M)` of a campaign of `runs` runs with `seed` on `threads` worker
/// threads (0: all cores); records come back in index order whatever the threads, and
/// `progress` hears of every finished run.
///
/// # Errors
/// [`Error::Input`] for a shard without runs or a draw that is invalid; [`Error::Failed`] when
/// the thread pool cannot start.
#[allow(clippy::too_many_arguments)]
pub fn run_campaign(
    case: &Case,
    designed: &Designed,
    runs: usize,
    seed: u64,
    shard: (usize, usize),
    threads: usize,
    progress: &dyn Progress,
) -> Result<CampaignRun, Error> {
    let indices = shard_runs(runs, shard)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| Error::Failed(format!("thread pool: {e}")))?;
    let started_unix_s = unix_now();
    let started = std::time::Instant::now();
    progress.campaign_start(indices.len());
    let records: Result<Vec<RunRecord>, Error> = pool.install(|| {
        indices
            .par_iter()
            .map(|&i| {
                let record = run_one(case, designed, i, seed, false).map(|(r, _)| r);
                progress.campaign_run_done();
                record
            })
            .collect()
    });
    progress.campaign_end();
    let records = records?;
    let seconds = started.elapsed().as_secs_f64();
    let threads = pool.current_num_threads();
    Ok(CampaignRun {
        result: ShardFile {
            case: case.name.clone(),
            case_source: case.source.clone(),
            fingerprint: case_fingerprint(case),
            seed,
            runs,
            shard: [shard.0, shard.1],
            settings: settings(case, designed),
            records,
            timing: vec![ShardTiming {
                shard: [shard.0, shard.1],
                seconds,
                threads,
                started_unix_s,
            }],
        },
        seconds,
        threads,
    })
}

/// A replayed campaign run ([`replay`]).
#[derive(Clone, Debug, serde::Serialize)]
pub struct Replay {
    /// The case's name.
    pub case: String,
    /// The campaign seed the run was drawn with.
    pub seed: u64,
    /// The names of the record's sampled parameters.
    pub param_names: Vec<String>,
    /// The run's record: equal to the campaign's row for this index and seed.
    pub record: RunRecord,
    /// Per loop, its trace (a loop whose simulation failed has none).
    #[serde(skip)]
    pub traces: Vec<(String, Trace)>,
}

/// Replays run `index` of the campaign with `seed` (default the case's): the same draw and the
/// same loops as that run of [`run_campaign`] (runs depend on (seed, index) alone), now with the
/// traces.
///
/// # Errors
/// As [`run_one`].
pub fn replay(
    case: &Case,
    designed: &Designed,
    index: usize,
    seed: Option<u64>,
) -> Result<Replay, Error> {
    let seed = seed.unwrap_or_else(|| plan(case, &designed.plant).seed);
    let (record, traces) = run_one(case, designed, index, seed, true)?;
    Ok(Replay {
        case: case.name.clone(),
        seed,
        param_names: designed
            .plant
            .param_names()
            .iter()
            .map(|s| s.to_string())
            .collect(),
        record,
        traces,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Criterion, Needs};

    #[test]
    fn each_loop_is_judged_only_on_the_criteria_it_has_what_they_need_for() {
        let criterion = |needs, limit| Criterion {
            key: "k".into(),
            metric: "m".into(),
            limit,
            needs,
            unit: String::new(),
            meaning: String::new(),
        };
        // β and r judge every loop; the estimate and u loops with a controller; the deviation
        // from the fault-free run loops whose controller the faults reach
        for run in LoopRun::NOMINAL {
            assert!(run.judged(Needs::Nothing), "{run:?}");
            assert_eq!(
                run.judged(Needs::Controller),
                run != LoopRun::OPEN_LOOP,
                "{run:?}"
            );
            assert_eq!(
                run.judged(Needs::FaultsOnController),
                run == LoopRun::FTC_FAULTS || run == LoopRun::NOFTC_FAULTS,
                "{run:?}"
            );
        }
        // a limit holds for finite values at or below it; a non-finite value fails; a
        // criterion without a limit is not judged
        let c = criterion(Needs::Nothing, Some(0.1));
        assert!(c.holds(0.1) && !c.holds(0.11) && !c.holds(f64::NAN) && !c.holds(f64::INFINITY));
        assert!(criterion(Needs::Nothing, None).holds(f64::INFINITY));
        // severity: > 1 fails; a zero limit (a flag) is 0 when met and above 1 when not
        assert_eq!(c.severity(0.05), 0.5);
        assert!(c.severity(0.2) > 1.0 && c.severity(f64::NAN).is_infinite());
        let flag = criterion(Needs::Nothing, Some(0.0));
        assert_eq!(flag.severity(0.0), 0.0);
        assert!(flag.severity(1.0) > 1.0 && !flag.holds(1.0) && flag.holds(0.0));
        // every name reads back to its loop, and no other name is one
        for run in LoopRun::NOMINAL {
            assert_eq!(LoopRun::from_name(run.name()), Some(run));
        }
        assert_eq!(LoopRun::from_name("ftc"), None);
    }

    /// Two shards of a 4-run campaign of the paper case, run for real, with their timing set
    /// to known figures: (3 s, 2 threads, from t = 1000 s) and (5 s, 1 thread, from 1001 s).
    fn two_timed_shards() -> (ShardFile, ShardFile) {
        let case = Case::load(None).unwrap();
        let d = crate::law::design_case(&case).unwrap();
        let shard = |k: usize, seconds: f64, threads: usize, started_unix_s: f64| {
            let mut s = run_campaign(&case, &d, 4, 3, (k, 2), 1, &crate::Silent)
                .unwrap()
                .result;
            s.timing = vec![ShardTiming {
                shard: [k, 2],
                seconds,
                threads,
                started_unix_s,
            }];
            s
        };
        (shard(0, 3.0, 2, 1000.0), shard(1, 5.0, 1, 1001.0))
    }

    #[test]
    fn merged_timing_is_the_shards_own_never_invented() {
        let (a, b) = two_timed_shards();
        // complete: compute time sums, wall time spans first start to last end (1006 − 1000)
        let s = summary(&merge(vec![b.clone(), a.clone()]).unwrap());
        assert_eq!(s["compute_seconds"], 8.0);
        assert_eq!(s["seconds"], 6.0);
        assert_eq!(s["threads"], 3);
        assert_eq!(s["runs_per_s"], 4.0 / 6.0);
        assert_eq!(s["shard_timing"][0]["shard"], serde_json::json!([0, 2]));
        assert_eq!(s["shard_timing"][1]["seconds"], 5.0);
        assert!(s.get("timing_unknown").is_none(), "{s}");

        // a shard of an older version (no timing): unknown, and the summary says which
        let mut old = b.clone();
        old.timing.clear();
        let s = summary(&merge(vec![a.clone(), old.clone()]).unwrap());
        for key in ["compute_seconds", "seconds", "threads", "runs_per_s"] {
            assert!(s[key].is_null(), "{key}: {s}");
        }
        assert!(s["timing_unknown"].as_str().unwrap().contains("1/2"), "{s}");
        let mut old_a = a.clone();
        old_a.timing.clear();
        let s = summary(&merge(vec![old_a, old]).unwrap());
        assert!(s["compute_seconds"].is_null());
        assert!(s["timing_unknown"].as_str().unwrap().contains("no timing"));

        // two timings for one shard are not a campaign's timing
        let mut twice = b.clone();
        twice.timing[0].shard = [0, 2];
        let s = summary(&merge(vec![a.clone(), twice]).unwrap());
        assert!(s["compute_seconds"].is_null(), "{s}");

        // a timing that is no duration is bad input naming the shard
        let mut bad = b;
        bad.timing[0].seconds = -1.0;
        let Err(Error::Input(why)) = merge(vec![a, bad]) else {
            panic!("a negative duration was merged");
        };
        assert!(why.contains("[1, 2]") && why.contains("seconds"), "{why}");
    }
}
