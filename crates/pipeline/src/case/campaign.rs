//! `[campaign]`: the distributions a Monte Carlo campaign samples, its fault kinds and its pass
//! criteria (docs/guide/campaigns.md, "Pass criteria").
//!
//! The plant's distributions default to ranges around the case's own vehicle and tyre
//! ([`relative_defaults`]): a case for a heavier car at another speed is sampled around that car,
//! not around the paper's.

use super::simulation::IntegratorChoice;
use rand::rngs::StdRng;
use rand::Rng;
use serde::{Deserialize, Serialize};
use vehicle::{TyreParams, VehicleParams};

/// A sampled scalar. In a file a table, `{ dist = "uniform", low = 1400.0, high = 1650.0 }`; a
/// bare number is refused saying so (with the table that fixes it at that number).
#[derive(Clone, Debug, PartialEq, Serialize, schemars::JsonSchema)]
#[serde(tag = "dist", rename_all = "snake_case", deny_unknown_fields)]
pub enum Dist {
    /// Always `value`.
    Fixed {
        /// The value.
        value: f64,
    },
    /// Uniform on [low, high].
    Uniform {
        /// Lower end.
        low: f64,
        /// Upper end.
        high: f64,
    },
    /// Normal, redrawn until inside [low, high] when bounds are given.
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation.
        std: f64,
        /// Optional lower bound.
        low: Option<f64>,
        /// Optional upper bound.
        high: Option<f64>,
    },
    /// One of `options`, equally likely.
    Choice {
        /// The values.
        options: Vec<f64>,
    },
}

/// [`Dist`] as a file's table holds it (the derived, tagged reading).
#[derive(Deserialize)]
#[serde(tag = "dist", rename_all = "snake_case", deny_unknown_fields)]
enum DistTable {
    Fixed {
        value: f64,
    },
    Uniform {
        low: f64,
        high: f64,
    },
    Normal {
        mean: f64,
        std: f64,
        low: Option<f64>,
        high: Option<f64>,
    },
    Choice {
        options: Vec<f64>,
    },
}

impl From<DistTable> for Dist {
    fn from(t: DistTable) -> Self {
        match t {
            DistTable::Fixed { value } => Dist::Fixed { value },
            DistTable::Uniform { low, high } => Dist::Uniform { low, high },
            DistTable::Normal {
                mean,
                std,
                low,
                high,
            } => Dist::Normal {
                mean,
                std,
                low,
                high,
            },
            DistTable::Choice { options } => Dist::Choice { options },
        }
    }
}

impl<'de> Deserialize<'de> for Dist {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Table;
        impl<'de> serde::de::Visitor<'de> for Table {
            type Value = Dist;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a distribution table, e.g. { dist = \"fixed\", value = 1500.0 } or { dist = \"uniform\", low = 1400.0, high = 1650.0 }")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Dist, A::Error> {
                DistTable::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(Dist::from)
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Dist, E> {
                Err(E::custom(format!(
                    "a distribution is a table, not a bare number: write {{ dist = \"fixed\", value = {v:?} }} to fix it at {v}, or {{ dist = \"uniform\", low = …, high = … }}"
                )))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Dist, E> {
                self.visit_f64(v as f64)
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Dist, E> {
                self.visit_f64(v as f64)
            }
        }
        d.deserialize_any(Table)
    }
}

impl Dist {
    fn check(&self, name: &str) -> Result<(), String> {
        let bad = |why: &str| Err(format!("{name}: {why}"));
        match self {
            Dist::Fixed { value } if !value.is_finite() => bad("non-finite value"),
            Dist::Uniform { low, high } if !(low.is_finite() && high.is_finite()) => {
                bad("non-finite bound")
            }
            Dist::Uniform { low, high } if low > high => {
                bad(&format!("lower bound {low} above upper bound {high}"))
            }
            Dist::Normal { std, .. } if !(std.is_finite() && *std >= 0.0) => {
                bad(&format!("std must be ≥ 0, got {std}"))
            }
            Dist::Normal {
                low: Some(l),
                high: Some(h),
                ..
            } if l > h => bad(&format!("lower bound {l} above upper bound {h}")),
            Dist::Normal { mean, .. } if !mean.is_finite() => bad("non-finite mean"),
            Dist::Choice { options } if options.is_empty() => bad("empty choice"),
            Dist::Choice { options } if options.iter().any(|v| !v.is_finite()) => {
                bad("non-finite option")
            }
            _ => Ok(()),
        }
    }

    /// One draw (a clamped normal falls back to the clamped mean after 1000 rejections).
    pub fn sample(&self, rng: &mut StdRng) -> f64 {
        match self {
            Dist::Fixed { value } => *value,
            Dist::Uniform { low, high } => {
                if high > low {
                    rng.random_range(*low..=*high)
                } else {
                    *low
                }
            }
            Dist::Normal {
                mean,
                std,
                low,
                high,
            } => {
                let (lo, hi) = (
                    low.unwrap_or(f64::NEG_INFINITY),
                    high.unwrap_or(f64::INFINITY),
                );
                for _ in 0..1000 {
                    let (u1, u2): (f64, f64) = (
                        rng.random_range(f64::EPSILON..1.0),
                        rng.random_range(0.0..1.0),
                    );
                    let v = mean + std * sim::random::box_muller(u1, u2);
                    if v >= lo && v <= hi {
                        return v;
                    }
                }
                mean.clamp(lo, hi)
            }
            Dist::Choice { options } => options[rng.random_range(0..options.len())],
        }
    }
}

/// Fault kinds a run may draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// Eq. (41) as in the case's scenario.
    Paper,
    /// A constant offset on [onset, onset + duration).
    Bias,
    /// A ramp reaching `magnitude` at the end of [onset, onset + duration).
    Drift,
    /// The sensor holds its reading on [onset, onset + duration).
    Stuck,
    /// Seeded white noise of standard deviation magnitude/3 on [onset, onset + duration) (RK4).
    Noise,
    /// Three bias pulses inside [onset, onset + duration).
    Intermittent,
    /// No fault.
    None,
}

/// `[campaign]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CampaignSection {
    /// Runs when `--runs` is not given.
    pub runs: usize,
    /// Seed when `--seed` is not given.
    pub seed: u64,
    /// Road friction μ_peak of the plant's tyres (the design keeps its own). Absent:
    /// U(0.7 μ, μ) of the case's `[tyre] mu_peak` (a wet-to-dry spread below the design road).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mu_peak: Option<Dist>,
    /// Plant speed U (m/s). Absent: N(U, 0.075 U) clamped to [0.8 U, 1.2 U] of `[vehicle] speed`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub speed: Option<Dist>,
    /// Plant mass (kg). Absent: U(14/15 m, 1.1 m) of `[vehicle] mass` (load from driver only to
    /// fully laden).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass: Option<Dist>,
    /// Plant yaw inertia (kg·m²). Absent: U(14/15 J, 1.1 J) of `[vehicle] yaw_inertia`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub yaw_inertia: Option<Dist>,
    /// Magic-formula C of the plant. Absent: fixed at `[tyre] shape_c`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shape_c: Option<Dist>,
    /// Magic-formula E of the plant. Absent: fixed at `[tyre] curvature_e`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub curvature_e: Option<Dist>,
    /// Factor on the disturbance amplitude.
    pub disturbance_scale: Dist,
    /// Shift of the disturbance in time (s).
    pub disturbance_shift: Dist,
    /// Factor on the driver's steering δ_d (the known input); default fixed 1.
    pub steer_scale: Dist,
    /// Shift of the driver's steering in time (s); default fixed 0.
    pub steer_shift: Dist,
    /// Fault kinds drawn with equal probability.
    pub fault_kinds: Vec<FaultKind>,
    /// Fault channel (1-based, column of D_f; for stuck-at: the sensor).
    pub fault_channel: Dist,
    /// Fault magnitude (rad/s).
    pub fault_magnitude: Dist,
    /// Fault onset (s).
    pub fault_onset: Dist,
    /// Fault duration (s).
    pub fault_duration: Dist,
    /// Pass criteria.
    pub pass: PassCriteria,
    /// `dp45` (adaptive; while a noise fault is on, RK4 at the scenario step) or `rk4` (at the
    /// scenario step, dense samples: reproduces `simulate`).
    pub integrator: IntegratorChoice,
    /// Relative tolerance of dp45.
    pub rtol: f64,
    /// Absolute tolerance of dp45: the states are O(0.01–1) rad or rad/s, so 1e-8 sits below
    /// the relative floor and five orders below the pass limits.
    pub atol: f64,
    /// Sample period of the metrics (s); maxima are taken over these samples.
    pub sample: f64,
}

/// A run passes when every limit that applies to its law holds. What each limit means for the
/// car, and which laws it judges (docs/guide/campaigns.md, "Pass criteria"):
///
/// | limit | physical meaning | judged for |
/// |---|---|---|
/// | `max_beta` | sideslip a driver can still catch: beyond a few degrees the car drifts, beyond ~0.5 rad it spins | every law |
/// | `max_r` | yaw rate the car may reach (with U, it bounds the lateral acceleration U r) | every law |
/// | `max_est_err_r` | the observer's yaw-rate estimate, which schedules (and for FTC drives) the law, stays close to the truth | FTC (with and without faults), no FTC |
/// | `max_dev_r` | fault tolerance: with faults the car yaws as it would without them (the reference is FTC without faults on the same plant) | FTC with faults, no FTC with faults |
/// | `max_u` | the actuator limit: active front steering has a few degrees of authority | FTC (with and without faults), no FTC |
///
/// u = 0 is judged on β and r only (it has no estimate, no input, and is not asked to follow the
/// controlled car). A limit that cannot fail for a design — `max_dev_r` of FTC when the law is
/// exactly decoupled from the faults (METHOD.md §3) — is reported as void, not as passed on merit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PassCriteria {
    /// max |β| (rad): the sideslip limit.
    pub max_beta: f64,
    /// max |r| (rad/s): the yaw-rate limit.
    pub max_r: f64,
    /// max |r̂ − r| (rad/s): the estimate the law uses.
    pub max_est_err_r: f64,
    /// max |r − r_faultfree| (rad/s): the faulty run against FTC without faults on the same plant.
    pub max_dev_r: f64,
    /// max |u| (rad): the actuator's authority u_max; absent: not judged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_u: Option<f64>,
}

impl Default for PassCriteria {
    fn default() -> Self {
        Self {
            max_beta: 0.15,
            max_r: 1.0,
            max_est_err_r: 0.5,
            max_dev_r: 0.15,
            max_u: None,
        }
    }
}

/// The default distributions of the plant, relative to the case's vehicle and tyre: mass and
/// yaw inertia U(14/15, 11/10) of the case's, speed N(U, 0.075 U) in [0.8 U, 1.2 U], μ_peak
/// U(0.7 μ, μ), C and E fixed at the case's. For the paper's car (1500 kg, 3000 kg·m², 20 m/s,
/// μ = 1) these are exactly the numbers used before the defaults became relative: mass
/// U(1400, 1650), J U(2800, 3300), U N(20, 1.5) in [16, 24], μ U(0.7, 1) (the ratios are
/// written as fractions so that the products are exact).
pub fn relative_defaults(v: &VehicleParams, t: &TyreParams) -> [(&'static str, Dist); 6] {
    let u = |low, high| Dist::Uniform { low, high };
    [
        ("mu_peak", u(t.mu_peak * 7.0 / 10.0, t.mu_peak)),
        (
            "speed",
            Dist::Normal {
                mean: v.speed,
                std: v.speed * 3.0 / 40.0,
                low: Some(v.speed * 4.0 / 5.0),
                high: Some(v.speed * 6.0 / 5.0),
            },
        ),
        ("mass", u(v.mass * 14.0 / 15.0, v.mass * 11.0 / 10.0)),
        (
            "yaw_inertia",
            u(v.yaw_inertia * 14.0 / 15.0, v.yaw_inertia * 11.0 / 10.0),
        ),
        ("shape_c", Dist::Fixed { value: t.shape_c }),
        (
            "curvature_e",
            Dist::Fixed {
                value: t.curvature_e,
            },
        ),
    ]
}

impl Default for CampaignSection {
    fn default() -> Self {
        let u = |low, high| Dist::Uniform { low, high };
        Self {
            runs: 200,
            seed: 1,
            mu_peak: None,
            speed: None,
            mass: None,
            yaw_inertia: None,
            shape_c: None,
            curvature_e: None,
            disturbance_scale: u(0.5, 1.5),
            disturbance_shift: u(-1.0, 1.0),
            steer_scale: Dist::Fixed { value: 1.0 },
            steer_shift: Dist::Fixed { value: 0.0 },
            fault_kinds: vec![
                FaultKind::Paper,
                FaultKind::Bias,
                FaultKind::Drift,
                FaultKind::Stuck,
                FaultKind::Noise,
                FaultKind::Intermittent,
                FaultKind::None,
            ],
            fault_channel: Dist::Choice {
                options: vec![1.0, 2.0],
            },
            fault_magnitude: u(0.05, 0.3),
            fault_onset: u(2.0, 12.0),
            fault_duration: u(2.0, 6.0),
            pass: PassCriteria::default(),
            integrator: IntegratorChoice::Dp45,
            rtol: 1e-6,
            atol: 1e-8,
            sample: 0.05,
        }
    }
}

/// The most runs one campaign may hold: every record stays in memory (about half a kilobyte
/// each) for runs.csv, the summary and the figures, so 10⁶ runs need about 0.5 GB. Larger
/// studies run as shards (`--shard K/M`), each under this bound.
pub const MAX_CAMPAIGN_RUNS: usize = 1_000_000;

/// Checks the number of runs one process holds against [`MAX_CAMPAIGN_RUNS`].
///
/// # Errors
/// Why the number is refused.
pub fn check_runs(runs: usize) -> Result<(), String> {
    if runs > MAX_CAMPAIGN_RUNS {
        Err(format!(
            "{runs} runs in one process are above the limit of {MAX_CAMPAIGN_RUNS} (every record is held in memory); split the campaign into shards (--shard K/M)"
        ))
    } else {
        Ok(())
    }
}

impl CampaignSection {
    /// The section with every plant distribution in force: an absent one takes its
    /// [`relative_defaults`] for this vehicle and tyre. What `validated()` stores as the case's
    /// campaign, and what campaign.json and summary.json record.
    pub fn in_force(mut self, v: &VehicleParams, t: &TyreParams) -> Self {
        let [mu, speed, mass, yaw, c, e] = relative_defaults(v, t).map(|(_, d)| d);
        for (slot, default) in [
            (&mut self.mu_peak, mu),
            (&mut self.speed, speed),
            (&mut self.mass, mass),
            (&mut self.yaw_inertia, yaw),
            (&mut self.shape_c, c),
            (&mut self.curvature_e, e),
        ] {
            slot.get_or_insert(default);
        }
        self
    }

    /// The sampled distributions in the order of `pipeline::campaign::PARAM_NAMES`; an absent
    /// plant distribution is the [`relative_defaults`] one for `v`, `t`.
    pub fn distributions(&self, v: &VehicleParams, t: &TyreParams) -> Vec<(&'static str, Dist)> {
        let rel = relative_defaults(v, t);
        let pick = |d: &Option<Dist>, k: usize| d.clone().unwrap_or_else(|| rel[k].1.clone());
        vec![
            ("mu_peak", pick(&self.mu_peak, 0)),
            ("speed", pick(&self.speed, 1)),
            ("mass", pick(&self.mass, 2)),
            ("yaw_inertia", pick(&self.yaw_inertia, 3)),
            ("shape_c", pick(&self.shape_c, 4)),
            ("curvature_e", pick(&self.curvature_e, 5)),
            ("disturbance_scale", self.disturbance_scale.clone()),
            ("disturbance_shift", self.disturbance_shift.clone()),
            ("steer_scale", self.steer_scale.clone()),
            ("steer_shift", self.steer_shift.clone()),
            ("fault_channel", self.fault_channel.clone()),
            ("fault_magnitude", self.fault_magnitude.clone()),
            ("fault_onset", self.fault_onset.clone()),
            ("fault_duration", self.fault_duration.clone()),
        ]
    }

    /// Validates every distribution and limit.
    ///
    /// # Errors
    /// A message naming the key and the reason.
    pub fn validate(&self) -> Result<(), String> {
        let optional = [
            ("mu_peak", &self.mu_peak),
            ("speed", &self.speed),
            ("mass", &self.mass),
            ("yaw_inertia", &self.yaw_inertia),
            ("shape_c", &self.shape_c),
            ("curvature_e", &self.curvature_e),
        ];
        for (name, d) in optional {
            if let Some(d) = d {
                d.check(name)?;
            }
        }
        for (name, d) in [
            ("disturbance_scale", &self.disturbance_scale),
            ("disturbance_shift", &self.disturbance_shift),
            ("steer_scale", &self.steer_scale),
            ("steer_shift", &self.steer_shift),
            ("fault_channel", &self.fault_channel),
            ("fault_magnitude", &self.fault_magnitude),
            ("fault_onset", &self.fault_onset),
            ("fault_duration", &self.fault_duration),
        ] {
            d.check(name)?;
        }
        if self.fault_kinds.is_empty() {
            return Err("fault_kinds: empty choice".into());
        }
        for (name, v) in [
            ("sample", self.sample),
            ("rtol", self.rtol),
            ("atol", self.atol),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name}: must be positive, got {v}"));
            }
        }
        let p = &self.pass;
        for (name, v) in [
            ("max_beta", p.max_beta),
            ("max_r", p.max_r),
            ("max_est_err_r", p.max_est_err_r),
            ("max_dev_r", p.max_dev_r),
            ("max_u", p.max_u.unwrap_or(1.0)),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("pass.{name}: must be a positive limit, got {v}"));
            }
        }
        Ok(())
    }
}
