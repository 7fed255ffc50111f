//! A campaign's records as files hold them: one record type for every plant and law (the
//! sampled parameters by name, per loop its metrics and pass, the bank's diagnosis), the shard
//! file (`--shard K/M` writes one, `merge` joins them), and its checks when read back.

use crate::case::campaign::FaultKind;
use crate::case::Case;
use crate::design::DesignFile;
use crate::law::bank::Diagnosis;
use crate::plant::Criterion;
use crate::Error;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// One loop of a run: its metrics (the plant's) and whether every criterion that judges it holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LoopOutcome {
    /// The plant's campaign metrics (∞ when the loop's simulation failed, written `"inf"`).
    #[serde(with = "crate::json_float::map")]
    pub metrics: BTreeMap<String, f64>,
    /// Every criterion that judges this loop holds.
    pub pass: bool,
}

/// One run: what was drawn and what happened to each loop.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// Run index.
    pub index: usize,
    /// Seed of its random stream.
    pub stream_seed: u64,
    /// Sampled parameters, in the order of [`CampaignSettings::param_names`].
    pub params: Vec<f64>,
    /// Fault kind drawn (`paper`: the scenario's own faults).
    pub fault: FaultKind,
    /// Per loop (`ftc_faults`, `ftc_faultfree`, `noftc_faults`, `open_loop`).
    pub loops: BTreeMap<String, LoopOutcome>,
    /// Worst ratio of an FTC-with-faults metric to its pass limit (> 1: failed; ∞ when its
    /// simulation failed, written `"inf"`); ranks the worst runs.
    #[serde(with = "crate::json_float")]
    pub ftc_severity: f64,
    /// Whether the run lies inside the design's certified budget (METHOD.md §8b): its plant in
    /// the design's range, the scenario's initial state, and the peaks of the driver's steer and
    /// the disturbance within the certified amplitudes. `None` when no budget covers the loop
    /// that runs.
    pub inside_budget: Option<bool>,
    /// Right-hand-side evaluations of its loops together (a failed simulation's are not
    /// counted): the run's cost in the integrator's own unit.
    pub rhs_evaluations: usize,
    /// A `[bank]` case: the bank's diagnosis of the FTC loop with faults.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diagnosis: Option<Diagnosis>,
}

impl RunRecord {
    /// A loop's outcome.
    pub fn outcome(&self, run: crate::law::LoopRun) -> Option<&LoopOutcome> {
        self.loops.get(run.name())
    }

    /// Whether a loop passed (a missing loop did not).
    pub fn passed(&self, run: crate::law::LoopRun) -> bool {
        self.outcome(run).is_some_and(|o| o.pass)
    }

    /// A loop's metric (NaN when absent).
    pub fn metric(&self, run: crate::law::LoopRun, metric: &str) -> f64 {
        self.outcome(run)
            .and_then(|o| o.metrics.get(metric).copied())
            .unwrap_or(f64::NAN)
    }
}

/// A criterion that cannot fail for a design, with the reason: reported beside the pass rates
/// so that a 100 % there is not read as an achievement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VoidCriterion {
    /// The `[campaign.pass]` key.
    pub criterion: String,
    /// The law it cannot fail for (a [`RunLaw::key`]).
    pub law: String,
    /// Why, with the measured residual.
    pub reason: String,
}

/// Relative residual below which the FTC law counts as exactly decoupled from the faults: the
/// design's matrices are stored to about 1e-16 relative, and what they compute to rounding.
pub const DECOUPLING_TOLERANCE: f64 = 1e-9;

/// Whether the designed FTC law is exactly decoupled from the faults (METHOD.md §3a, §3b): a
/// fault f enters y as D_f f; it reaches the runtime (METHOD.md §4: `ż = Σ μ̂_j T(M_j z + B̄_j
/// u_tot + N_j y)`, `x̂ = z + H y`, `u = Σ μ̂_k K_k (y − D_f f̂)`, premise from the state part
/// of x̂ — or, with a measured premise (§6a), from rows of y with rows · D_f = 0, which no fault
/// reaches either) only through T N_j D_f, [I_n 0] H D_f and K_k (I − D_f [0 I_s] H) D_f. When all three
/// vanish, z, the state estimate, μ̂ and u — hence the plant's trajectory — are the same with
/// and without faults, and |r − r_faultfree| of FTC is identically 0: the criterion cannot fail.
/// A stuck sensor k acts as a fault D_f⁺(y_held − y) only when e_k lies in the range of D_f,
/// so the stuck sensors the campaign can draw (1..=s) are checked too. Returns the largest
/// relative residual; decoupled when it is at most [`DECOUPLING_TOLERANCE`].
pub fn ftc_fault_coupling(design: &DesignFile, df: &nalgebra::DMatrix<f64>) -> f64 {
    use nalgebra::DMatrix;
    let law = design.runtime_law();
    let (p, s) = df.shape();
    let nx = law.h.nrows().saturating_sub(s);
    let rel = |m: &DMatrix<f64>, scale: f64| m.amax() / scale.max(f64::MIN_POSITIVE);
    let mut worst = 0.0f64;
    for nj in law.n {
        let tn = law.t * nj;
        worst = worst.max(rel(&(&tn * df), tn.amax() * df.amax()));
    }
    let hx = law.h.rows(0, nx).into_owned();
    worst = worst.max(rel(&(&hx * df), law.h.amax().max(1.0) * df.amax()));
    let hf = law.h.rows(nx, s).into_owned();
    let pass_through = DMatrix::<f64>::identity(p, p) - df * &hf;
    for k in law.k {
        let kk = k * &pass_through * df;
        worst = worst.max(rel(&kk, k.amax().max(f64::MIN_POSITIVE) * df.amax()));
    }
    // stuck sensors 1..=s (the campaign's channels) must be fault directions
    if let Some(pinv) = tsmodel::linalg::pseudo_inverse(df) {
        let proj = df * pinv;
        for k in 0..s.min(p) {
            let mut e = nalgebra::DVector::<f64>::zeros(p);
            e[k] = 1.0;
            worst = worst.max((&e - &proj * &e).amax());
        }
    } else {
        worst = f64::INFINITY;
    }
    worst
}

/// The criteria that cannot fail for this design and campaign, with their reasons: a
/// deviation from the fault-free run (`dev_*`) of FTC with faults when the one-observer FTC law
/// is exactly decoupled from the faults ([`ftc_fault_coupling`]; a bank's law switches, so it
/// is not), and a criterion without a limit.
pub fn void_criteria(design: &DesignFile, criteria: &[Criterion]) -> Vec<VoidCriterion> {
    let coupling = ftc_fault_coupling(design, &design.plant.df);
    let mut v = Vec::new();
    for c in criteria {
        match c.limit {
            Some(limit)
                if c.metric.starts_with("dev_")
                    && design.bank.is_none()
                    && coupling <= DECOUPLING_TOLERANCE =>
            {
                v.push(VoidCriterion {
                    criterion: c.key.clone(),
                    law: crate::law::LoopRun::FTC_FAULTS.name().into(),
                    reason: format!(
                        "the FTC law is exactly decoupled from the faults (METHOD.md §3: T N_j D_f, the state part of H D_f and K_k (I − D_f [0 I] H) D_f vanish to {coupling:.1e} relative), so FTC with faults runs the same trajectory as without them and its deviation is 0 up to integration error: {} = {limit} cannot fail",
                        c.key
                    ),
                });
            }
            None => v.push(VoidCriterion {
                criterion: c.key.clone(),
                law: "all".into(),
                reason: format!("{} is not given: {} is not judged", c.key, c.meaning),
            }),
            _ => {}
        }
    }
    v
}

/// The settings a campaign ran with: what was sampled and how it was judged.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CampaignSettings {
    /// The loops of every run.
    pub loops: Vec<String>,
    /// Names of the sampled parameters (runs.csv columns).
    pub param_names: Vec<String>,
    /// The plant's metrics of every loop.
    pub metric_names: Vec<String>,
    /// The distributions in force (the vehicle's `[campaign]`, a `[ts]` case's `[ts.campaign]`).
    pub distributions: serde_json::Value,
    /// The pass criteria.
    pub criteria: Vec<Criterion>,
    /// Criteria that cannot fail, with the reason.
    pub void_criteria: Vec<VoidCriterion>,
    /// The design's certified budget, in physical units (absent without one that covers the
    /// loop that runs).
    pub certified_budget: Option<BudgetSummary>,
    /// A `[bank]` case's bank as the summary states it (thresholds, dwell time, the switched
    /// loop's certificate).
    #[serde(default)]
    pub bank: Option<serde_json::Value>,
}

/// The certified budget of the design a campaign ran (METHOD.md §8b), as its summary states it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BudgetSummary {
    /// Certified |δ_d| amplitude (rad).
    pub steer_rad: f64,
    /// Certified |d| amplitude.
    pub disturbance: f64,
    /// Unit of `disturbance`.
    pub disturbance_unit: String,
    /// Certified scale of the nominal amplitudes.
    pub scale_of_nominal: f64,
    /// Speed range the design covers (m/s).
    pub speed_range: [f64; 2],
    /// Friction range the design covers.
    pub mu_range: [f64; 2],
    /// What the budget covers, in words.
    pub covers: String,
}

impl BudgetSummary {
    /// From a design's budget and the case's range (nominal speed and friction without one).
    pub fn of(case: &Case, b: &crate::design::CertifiedBudget) -> Self {
        let range = case.range_or_nominal();
        let (speed_range, mu_range) = (range.speed, range.mu_peak);
        Self {
            steer_rad: b.steer_rad,
            disturbance: b.disturbance,
            disturbance_unit: b.disturbance_unit.clone(),
            scale_of_nominal: b.scale_of_nominal,
            speed_range,
            mu_range,
            covers: b.covers.clone(),
        }
    }
}

/// A shard of a campaign (or a whole one): what `--shard` writes and `merge` reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardFile {
    /// Case name.
    pub case: String,
    /// How the case was named to the command: an embedded name or the path of its file, as
    /// the replay commands print it.
    pub case_source: String,
    /// [`case_fingerprint`] of the case the runs were designed and simulated from.
    pub fingerprint: String,
    /// Campaign seed.
    pub seed: u64,
    /// Total runs of the campaign.
    pub runs: usize,
    /// `[K, M]`: runs with i mod M = K.
    pub shard: [usize; 2],
    /// What was sampled and how it was judged.
    pub settings: CampaignSettings,
    /// The records, in index order.
    pub records: Vec<RunRecord>,
    /// How long the runs took, one entry per shard whose records this file holds, as the
    /// process that ran the shard measured it.
    #[serde(default)]
    pub timing: Vec<ShardTiming>,
}

/// A fingerprint of what a campaign's runs depend on besides their index and seed: the case as
/// read (every section) and the tsftc version, by FNV-1a 64 of its JSON (stable across
/// platforms and builds, unlike the standard hasher). Shards merge only with equal
/// fingerprints: a shard designed from an edited case file or by another version is another
/// campaign.
pub fn case_fingerprint(case: &Case) -> String {
    let text = serde_json::to_string(case).unwrap_or_default() + env!("CARGO_PKG_VERSION");
    let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    });
    format!("{hash:016x}")
}

/// The measured time of one shard's runs (the design excluded), as its process saw it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardTiming {
    /// `[K, M]` of the shard measured.
    pub shard: [usize; 2],
    /// Wall-clock seconds of the shard's runs.
    pub seconds: f64,
    /// Worker threads the runs were spread over.
    pub threads: usize,
    /// Unix time (s) at which the runs started, on the clock of the machine that ran them.
    pub started_unix_s: f64,
}

impl ShardTiming {
    /// A shard's timing that can be summed: finite, non-negative, at least one thread.
    fn check(&self) -> Result<(), String> {
        if !(self.seconds.is_finite() && self.seconds >= 0.0) {
            return Err(format!("seconds = {} is not a duration", self.seconds));
        }
        if !(self.started_unix_s.is_finite() && self.started_unix_s >= 0.0) {
            return Err(format!(
                "started_unix_s = {} is not a time",
                self.started_unix_s
            ));
        }
        if self.threads == 0 {
            return Err("threads = 0".into());
        }
        Ok(())
    }
}

/// Seconds since the Unix epoch on this machine's clock (0 for a clock set before it), the
/// start of a [`ShardTiming`].
pub fn unix_now() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The runs of shard `(K, M)` of a campaign of `runs` runs, or why it holds none: checked before
/// any design work.
///
/// # Errors
/// [`Error::Input`] for `M = 0`, `K ≥ M`, a shard without runs (`K ≥ runs`), or more runs in
/// one process than [`crate::case::campaign::MAX_CAMPAIGN_RUNS`].
pub fn shard_runs(runs: usize, shard: (usize, usize)) -> Result<Vec<usize>, Error> {
    let (k, m) = shard;
    if m == 0 || k >= m || k >= runs {
        return Err(Error::Input(format!(
            "--runs {runs} --shard {k}/{m}: the shard holds no run (K < M and K < runs)"
        )));
    }
    let held: Vec<usize> = (k..runs).step_by(m).collect();
    crate::case::campaign::check_runs(held.len())
        .map_err(|why| Error::Input(format!("--runs {runs}: {why}")))?;
    Ok(held)
}

/// The indices of merged records, sorted: each of `0..runs` exactly once (a campaign's and a
/// `[ts]` campaign's merge alike).
///
/// # Errors
/// [`Error::Input`] naming the first run missing or duplicated, or the count present.
pub(crate) fn check_every_run_once(
    sorted: impl ExactSizeIterator<Item = usize>,
    runs: usize,
) -> Result<(), Error> {
    let present = sorted.len();
    for (expected, index) in sorted.enumerate() {
        if index != expected {
            return Err(Error::Input(format!(
                "merge: run {expected} is missing or duplicated (found {index})"
            )));
        }
    }
    if present != runs {
        return Err(Error::Input(format!(
            "merge: {present} of {runs} runs present"
        )));
    }
    Ok(())
}

/// Merges shards into one campaign: one split, each of its shards exactly once, every index
/// exactly once.
///
/// # Errors
/// [`Error::Input`] for no shards, shards of different campaigns (case, fingerprint, seed,
/// runs, settings) or splits, a shard given twice or missing, a record outside its shard's
/// share, a timing that is no duration, or a missing or repeated run.
pub fn merge(shards: Vec<ShardFile>) -> Result<ShardFile, Error> {
    let total: usize = shards.iter().map(|s| s.records.len()).sum();
    crate::case::campaign::check_runs(total)
        .map_err(|why| Error::Input(format!("merge: {why}")))?;
    let first = shards
        .first()
        .ok_or_else(|| Error::Input("merge: no shard files".into()))?;
    let (m, runs) = (first.shard[1], first.runs);
    if m == 0 || m > runs.max(1) {
        return Err(Error::Input(format!(
            "merge: shard {:?}: a split into {m} shards of {runs} runs",
            first.shard
        )));
    }
    let mut seen = vec![false; m];
    let mut records = Vec::new();
    let mut timing = Vec::new();
    for s in &shards {
        if s.case != first.case
            || s.fingerprint != first.fingerprint
            || s.seed != first.seed
            || s.runs != first.runs
            || s.settings != first.settings
        {
            return Err(Error::Input(format!(
                "merge: shard {:?} is from another campaign (case '{}' from {}: another case, an edited case file or another tsftc version, another seed or run count, or other settings)",
                s.shard, s.case, s.case_source
            )));
        }
        let [k, mk] = s.shard;
        if mk != m || k >= m {
            return Err(Error::Input(format!(
                "merge: shard {k}/{mk} is not of the split into {m} of shard {:?}",
                first.shard
            )));
        }
        if std::mem::replace(&mut seen[k], true) {
            return Err(Error::Input(format!("merge: shard {k}/{m} is given twice")));
        }
        if let Some(r) = s.records.iter().find(|r| r.index % m != k) {
            return Err(Error::Input(format!(
                "merge: shard {k}/{m} holds run {}, which is not of its share",
                r.index
            )));
        }
        for t in &s.timing {
            t.check().map_err(|why| {
                Error::Input(format!(
                    "merge: shard {:?}: timing {:?}: {why}",
                    s.shard, t.shard
                ))
            })?;
        }
        records.extend(s.records.iter().cloned());
        timing.extend(s.timing.iter().cloned());
    }
    let missing: Vec<String> = (0..m)
        .filter(|&k| !seen[k] && k < runs)
        .map(|k| format!("{k}/{m}"))
        .collect();
    if !missing.is_empty() {
        return Err(Error::Input(format!(
            "merge: shard {} of the split into {m} not given",
            missing.join(", ")
        )));
    }
    timing.sort_by_key(|t| t.shard);
    records.sort_by_key(|r| r.index);
    check_every_run_once(records.iter().map(|r| r.index), runs)?;
    Ok(ShardFile {
        shard: [0, 1],
        records,
        // kept even when some shards lack it: the summary reports the time only when complete
        timing,
        ..first.clone()
    })
}

/// Reads campaign shard files: each input is a `shard-*.json` file, or a directory whose
/// `shard-*.json` files are taken in name order.
///
/// # Errors
/// [`Error::Read`] or [`Error::Json`] naming the file; [`Error::Input`] for a record whose
/// sampled parameters or loops do not match the file's settings.
pub fn read_shards(inputs: &[std::path::PathBuf]) -> Result<Vec<ShardFile>, Error> {
    let mut shards = Vec::new();
    for input in inputs {
        let files: Vec<std::path::PathBuf> = if input.is_dir() {
            let mut v: Vec<std::path::PathBuf> = std::fs::read_dir(input)
                .map_err(|source| Error::Read {
                    path: input.clone(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name().is_some_and(|n| {
                        let n = n.to_string_lossy();
                        n.starts_with("shard-") && n.ends_with(".json")
                    })
                })
                .collect();
            v.sort();
            v
        } else {
            vec![input.clone()]
        };
        for f in files {
            let text = std::fs::read_to_string(&f).map_err(|source| Error::Read {
                path: f.clone(),
                source,
            })?;
            let shard: ShardFile = serde_json::from_str(&text).map_err(|source| Error::Json {
                path: f.clone(),
                what: "shard file",
                source,
            })?;
            // every record must carry what runs.csv, the summary and the figures read
            let s = &shard.settings;
            if let Some(r) = shard.records.iter().find(|r| {
                r.params.len() != s.param_names.len()
                    || !r.loops.keys().eq(sorted(&s.loops).iter())
                    || r.loops
                        .values()
                        .any(|o| !o.metrics.keys().eq(sorted(&s.metric_names).iter()))
            }) {
                return Err(Error::Input(format!(
                    "{}: run {}: its record must hold the {} sampled parameters ({}) and, for each loop of {}, the metrics {}",
                    f.display(),
                    r.index,
                    s.param_names.len(),
                    s.param_names.join(", "),
                    s.loops.join(", "),
                    s.metric_names.join(", ")
                )));
            }
            shards.push(shard);
        }
    }
    Ok(shards)
}

fn sorted(v: &[String]) -> Vec<String> {
    let mut v = v.to_vec();
    v.sort();
    v
}

/// `K/M` of `--shard`.
///
/// ```
/// assert_eq!(pipeline::campaign::record::parse_shard("2/4")?, (2, 4));
/// assert!(pipeline::campaign::record::parse_shard("4/4").is_err());
/// # Ok::<(), pipeline::Error>(())
/// ```
///
/// # Errors
/// [`Error::Input`] unless 0 ≤ K < M.
pub fn parse_shard(s: &str) -> Result<(usize, usize), Error> {
    let bad = || Error::Input(format!("--shard '{s}': expected K/M with 0 ≤ K < M"));
    let (k, m) = s.split_once('/').ok_or_else(bad)?;
    let (k, m): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        m.trim().parse().map_err(|_| bad())?,
    );
    if m == 0 || k >= m {
        return Err(bad());
    }
    Ok((k, m))
}
