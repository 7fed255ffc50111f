//! A campaign's results for people and files: runs.csv, summary.json (the same top-level keys
//! for every case), the pass rates and the replay commands.

use super::record::{RunRecord, ShardFile, VoidCriterion};
use crate::law::LoopRun;
use serde_json::{json, Value};

/// The loops of a campaign file, as [`LoopRun`]s (in its settings' order).
fn loops_of(f: &ShardFile) -> Vec<LoopRun> {
    f.settings
        .loops
        .iter()
        .filter_map(|n| LoopRun::from_name(n))
        .collect()
}

fn number(v: f64) -> String {
    format!("{v:.9e}")
}

/// runs.csv text, in run-index order: the index and stream seed, the sampled parameters, the
/// fault kind, inside the budget, then per loop its metrics and pass (`ftc_faults_max_beta`, …,
/// `ftc_faults_pass`); a `[bank]` case's diagnosis of the FTC loop follows.
pub fn runs_csv(f: &ShardFile) -> String {
    let s = &f.settings;
    let mut out = String::from("index,stream_seed");
    for p in &s.param_names {
        out += &format!(",{p}");
    }
    out += ",fault,inside_budget";
    for l in &s.loops {
        for m in &s.metric_names {
            out += &format!(",{l}_{m}");
        }
        out += &format!(",{l}_pass");
    }
    let bank = f.records.iter().any(|r| r.diagnosis.is_some());
    if bank {
        out += ",fault_sensor,fault_size,detection_delay_s,isolation_delay_s,correct_isolation,false_alarm,false_isolation,missed_detection,switches";
    }
    out.push('\n');
    let opt = |v: Option<f64>| v.map_or(String::new(), number);
    let optb = |v: Option<bool>| v.map_or(String::new(), |b| b.to_string());
    for r in &f.records {
        out += &format!("{},{}", r.index, r.stream_seed);
        for p in &r.params {
            out += &format!(",{}", number(*p));
        }
        out += &format!(
            ",{}",
            serde_json::to_value(r.fault)
                .ok()
                .and_then(|v| v.as_str().map(String::from))
                .unwrap_or_default()
        );
        out += &format!(",{}", optb(r.inside_budget));
        for l in &s.loops {
            let o = r.loops.get(l);
            for m in &s.metric_names {
                let v = o
                    .and_then(|o| o.metrics.get(m))
                    .copied()
                    .unwrap_or(f64::NAN);
                out += &format!(",{}", number(v));
            }
            out += &format!(",{}", o.is_some_and(|o| o.pass));
        }
        if bank {
            let d = r.diagnosis.clone().unwrap_or_default();
            out += &format!(
                ",{},{},{},{},{},{},{},{},{}",
                d.fault_sensor.map_or(String::new(), |v| v.to_string()),
                number(d.fault_size),
                opt(d.detection_delay_s),
                opt(d.isolation_delay_s),
                optb(d.correct_isolation),
                d.false_alarm,
                d.false_isolation,
                optb(d.missed_detection),
                d.switches
            );
        }
        out.push('\n');
    }
    out
}

fn quantiles(mut v: Vec<f64>) -> serde_json::Value {
    v.sort_by(f64::total_cmp);
    let q = |p: f64| {
        v.get(((v.len() as f64 - 1.0) * p).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    serde_json::json!({"p05": q(0.05), "p50": q(0.5), "p95": q(0.95), "max": v.last().copied().unwrap_or(f64::NAN)})
}

/// Pass rate of each loop (fractions in [0, 1]).
pub fn pass_rates(f: &ShardFile) -> Vec<(LoopRun, f64)> {
    let n = f.records.len().max(1) as f64;
    loops_of(f)
        .into_iter()
        .map(|run| {
            let passed = f.records.iter().filter(|r| r.passed(run)).count();
            (run, passed as f64 / n)
        })
        .collect()
}

/// The pass criteria with their meaning, the loops each judges, its pass rate per loop and
/// whether it is void.
fn criteria_json(f: &ShardFile) -> Value {
    let s = &f.settings;
    let mut out = serde_json::Map::new();
    for c in &s.criteria {
        let judged: Vec<LoopRun> = loops_of(f)
            .into_iter()
            .filter(|l| l.judged(c.needs))
            .collect();
        let void: Vec<&VoidCriterion> = s
            .void_criteria
            .iter()
            .filter(|v| v.criterion == c.key)
            .collect();
        let n = f.records.len().max(1) as f64;
        let rates: serde_json::Map<String, Value> = judged
            .iter()
            .map(|&l| {
                let held = f
                    .records
                    .iter()
                    .filter(|r| c.holds(r.metric(l, &c.metric)))
                    .count();
                (l.name().to_string(), json!(held as f64 / n))
            })
            .collect();
        out.insert(
            c.key.clone(),
            json!({
                "metric": c.metric, "limit": c.limit, "unit": c.unit, "meaning": c.meaning,
                "judged_for": judged.iter().map(|l| l.name()).collect::<Vec<_>>(),
                "pass_rate": rates, "void": void,
            }),
        );
    }
    Value::Object(out)
}

/// Runs inside and outside the certified budget and their pass rates per loop;
/// `failures_inside` counts runs inside the budget whose FTC loops (with or without faults)
/// fail — each one a bug (METHOD.md §8). Null without a budget that covers the loop.
pub fn budget_counts(f: &ShardFile) -> Value {
    if f.records.iter().all(|r| r.inside_budget.is_none()) {
        return Value::Null;
    }
    let part = |inside: bool| {
        let runs: Vec<&RunRecord> = f
            .records
            .iter()
            .filter(|r| r.inside_budget == Some(inside))
            .collect();
        let rates: serde_json::Map<String, Value> = loops_of(f)
            .into_iter()
            .map(|l| {
                let pass = runs.iter().filter(|r| r.passed(l)).count();
                let rate = if runs.is_empty() {
                    Value::Null
                } else {
                    json!(pass as f64 / runs.len() as f64)
                };
                (l.name().to_string(), rate)
            })
            .collect();
        json!({"runs": runs.len(), "pass_rate": rates})
    };
    let failures_inside: Vec<usize> = f
        .records
        .iter()
        .filter(|r| {
            r.inside_budget == Some(true)
                && !(r.passed(LoopRun::FTC_FAULTS) && r.passed(LoopRun::FTC_FAULTFREE))
        })
        .map(|r| r.index)
        .collect();
    json!({
        "inside": part(true),
        "outside": part(false),
        "failures_inside": failures_inside.len(),
        "failing_runs_inside": failures_inside,
    })
}

/// summary.json of a campaign, the same top-level keys for every case:
///
/// - `case`, `seed`, `runs`; `pass_rate.<loop>` (fractions); `criteria.<key>` (metric, limit,
///   unit, meaning, the loops it judges, its pass rate per loop, void flags); `distributions`
///   (what was sampled, in force); `param_names`;
/// - `certified_budget` and `budget` (counts inside and outside, failures inside), null
///   without a budget that covers the loop that runs;
/// - `quantiles.<metric>.<loop>` (p05, p50, p95, max); `worst` (the five worst FTC runs with
///   their replay commands); `worst_failing.<loop>` (each loop's worst failing run and its
///   replay command, null when none fails);
/// - `bank`, `diagnosis` (a `[bank]` case's bank and its diagnosis rates; null otherwise);
/// - timing: `compute_seconds` sums the shards' run seconds (the design excluded), `seconds`
///   is the wall time from the first shard's start to the last one's end, `threads` the worker
///   threads over all shards, `runs_per_s` runs per wall second, `shard_timing` each shard's
///   own figures; when any shard's timing is unknown these are null and `timing_unknown` says
///   why (nothing is invented).
pub fn summary(f: &ShardFile) -> Value {
    let s = &f.settings;
    let loops = loops_of(f);
    let mut q = serde_json::Map::new();
    for m in &s.metric_names {
        let per_loop: serde_json::Map<String, Value> = loops
            .iter()
            .map(|&l| {
                (
                    l.name().to_string(),
                    quantiles(f.records.iter().map(|r| r.metric(l, m)).collect()),
                )
            })
            .collect();
        q.insert(m.clone(), Value::Object(per_loop));
    }
    let run_json = |r: &RunRecord| {
        json!({
            "index": r.index, "seed": f.seed, "stream_seed": r.stream_seed, "fault": r.fault,
            "ftc_severity": r.ftc_severity,
            "ftc_faults": r.outcome(LoopRun::FTC_FAULTS).map(|o| serde_json::to_value(o).unwrap_or_default()),
            "replay": replay_command(f, r.index),
        })
    };
    let mut worst: Vec<&RunRecord> = f.records.iter().collect();
    worst.sort_by(|a, b| {
        b.ftc_severity
            .total_cmp(&a.ftc_severity)
            .then(a.index.cmp(&b.index))
    });
    let worst: Vec<Value> = worst.iter().take(5).map(|r| run_json(r)).collect();
    let worst_failing: serde_json::Map<String, Value> = loops
        .iter()
        .map(|&l| {
            let crit: Vec<_> = s.criteria.iter().filter(|c| l.judged(c.needs)).collect();
            let severity = |r: &RunRecord| {
                crit.iter()
                    .map(|c| c.severity(r.metric(l, &c.metric)))
                    .fold(0.0, f64::max)
            };
            let failing = f.records.iter().filter(|r| !r.passed(l)).max_by(|a, b| {
                severity(a)
                    .total_cmp(&severity(b))
                    .then(b.index.cmp(&a.index))
            });
            let v = failing.map_or(
                Value::Null,
                |r| json!({"index": r.index, "replay": replay_command(f, r.index)}),
            );
            (l.name().to_string(), v)
        })
        .collect();
    let rates: serde_json::Map<String, Value> = pass_rates(f)
        .into_iter()
        .map(|(l, v)| (l.name().to_string(), v.into()))
        .collect();
    let (compute, seconds, threads, unknown) = match timing_totals(f) {
        Ok((c, s, t)) => (Some(c), Some(s), Some(t), None),
        Err(why) => (None, None, None, Some(why)),
    };
    let runs_per_s = seconds
        .filter(|&s| s > 0.0)
        .map(|s| f.records.len() as f64 / s);
    let diagnoses: Vec<&crate::law::bank::Diagnosis> = f
        .records
        .iter()
        .filter_map(|r| r.diagnosis.as_ref())
        .collect();
    let diagnosis = if diagnoses.is_empty() {
        Value::Null
    } else {
        crate::law::bank::report::diagnosis_summary(&diagnoses)
    };
    let mut v = json!({
        "case": f.case, "seed": f.seed, "runs": f.records.len(),
        "pass_rate": rates,
        "criteria": criteria_json(f),
        "distributions": s.distributions,
        "param_names": s.param_names,
        "certified_budget": s.certified_budget,
        "budget": budget_counts(f),
        "quantiles": q, "worst": worst, "worst_failing": worst_failing,
        "bank": s.bank,
        "diagnosis": diagnosis,
        "seconds": seconds, "threads": threads,
        "compute_seconds": compute, "runs_per_s": runs_per_s, "shard_timing": f.timing,
    });
    if let Some(why) = unknown {
        v["timing_unknown"] = why.into();
    }
    v
}

/// One line of pass rates for printing: `FTC with faults 45.0 %, …`, with a void criterion
/// named after its loop.
pub fn pass_rate_line(f: &ShardFile) -> String {
    let void = |run: LoopRun| {
        f.settings
            .void_criteria
            .iter()
            .filter(|v| v.law == run.name())
            .map(|v| format!(" ({} void)", v.criterion))
            .collect::<String>()
    };
    pass_rates(f)
        .iter()
        .map(|(run, v)| format!("{} {:.1} %{}", run.words(), 100.0 * v, void(*run)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// What the timing of a campaign tells: the summed compute seconds of its shards, the wall
/// seconds from the first shard's start to the last one's end (at least the longest shard;
/// the starts are read on each machine's own clock, so skew between nodes enters), and the
/// threads over all shards — or why they are unknown: a shard without timing (a file of an
/// older version) or entries that are not exactly one per shard of a single split.
fn timing_totals(f: &ShardFile) -> Result<(f64, f64, usize), String> {
    let first = f
        .timing
        .first()
        .ok_or("no timing: the shard files carry none (written by an older version)")?;
    let m = first.shard[1];
    let mut timed: Vec<usize> = Vec::new();
    for t in &f.timing {
        if t.shard[1] != m || t.shard[0] >= m || timed.contains(&t.shard[0]) {
            return Err(format!(
                "timing entries {:?} are not one per shard of a single split",
                f.timing.iter().map(|t| t.shard).collect::<Vec<_>>()
            ));
        }
        timed.push(t.shard[0]);
    }
    let mut missing: Vec<usize> = f
        .records
        .iter()
        .map(|r| r.index % m)
        .filter(|k| !timed.contains(k))
        .collect();
    missing.sort_unstable();
    missing.dedup();
    if !missing.is_empty() {
        return Err(format!(
            "no timing for shard(s) {} of {m} (written by an older version)",
            missing
                .iter()
                .map(|k| format!("{k}/{m}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    let compute: f64 = f.timing.iter().map(|t| t.seconds).sum();
    let start = f
        .timing
        .iter()
        .map(|t| t.started_unix_s)
        .fold(f64::INFINITY, f64::min);
    let end = f
        .timing
        .iter()
        .map(|t| t.started_unix_s + t.seconds)
        .fold(0.0, f64::max);
    let threads = f.timing.iter().map(|t| t.threads).sum();
    // every shard's own span lies inside [start, end], so this is at least the longest shard
    Ok((compute, end - start, threads))
}

/// The command that replays run `index` of a campaign, as a user types it: the case as it was
/// named to the command (a path is quoted for a POSIX shell when it needs it).
pub fn replay_command(f: &ShardFile, index: usize) -> String {
    let source = if f.case_source.is_empty() {
        &f.case
    } else {
        &f.case_source
    };
    let plain = source
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_./+,:@".contains(c));
    let quoted = if plain {
        source.clone()
    } else {
        format!("'{}'", source.replace('\'', "'\\''"))
    };
    format!("tsftc simulate {quoted} --replay {index} --seed {}", f.seed)
}
