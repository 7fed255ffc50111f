//! Case files (TOML): one file holds everything a run needs. Sections: `[vehicle]`, `[tyre]`,
//! `[fit]`, `[model]` for the vehicle, or `[ts]` for a T–S model of one's own ([`ts`]).
//! Unknown keys are errors (a typo must not silently take a default).
//! The shipped cases are embedded in the binary and can be named instead of a path.

pub mod bank;
pub mod campaign;
pub mod schema;
pub mod simulation;
pub mod ts;
pub mod written;

use crate::Error;
use serde::{Deserialize, Serialize};
use std::path::Path;
use vehicle::{FitParams, Sensors, TyreParams, VehicleParams};

/// `[model]`: how the vehicle becomes a T–S plant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    /// Which gyros can fail.
    pub sensors: Sensors,
    /// N·m of yaw moment per unit of the disturbance d (1000: d in kN·m).
    pub disturbance_unit: f64,
    /// The operating range the design covers (speed measured, friction not); absent: the
    /// nominal speed and friction only (`[model.range]`, METHOD.md §7a).
    pub range: Option<vehicle::OperatingRange>,
}

impl Default for ModelSection {
    fn default() -> Self {
        Self {
            sensors: Sensors::PaperTwoGyros,
            disturbance_unit: 1000.0,
            range: None,
        }
    }
}

/// `[certificate]`: the closed-loop check.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct CertificateSection {
    /// Strict-LMI margin of the certificate.
    pub margin: f64,
}

impl Default for CertificateSection {
    fn default() -> Self {
        Self { margin: 1e-7 }
    }
}

/// `[performance]`: the controller is designed for the L2 gain from the driver's steer δ_d and
/// the disturbance d to `z = [w_r (r − r_ref); w_β β; w_u u]` (METHOD.md §9) instead of the
/// paper's minimal gain at a fixed decay rate. `r_ref = k_ref(U) δ_d` is the steady-state yaw
/// rate of the small-slip rule at each speed corner; the inputs are normalised by their
/// nominal amplitudes, so γ compares the response to the input "at its nominal size".
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct PerformanceSection {
    /// w_r, weight of the yaw-rate tracking error (per rad/s).
    pub yaw_tracking: f64,
    /// w_β, weight of the sideslip angle (per rad).
    pub sideslip: f64,
    /// w_u, weight of the controller's steering (per rad).
    pub effort: f64,
    /// Nominal amplitude of the driver's steer δ_d (rad).
    pub steer_amplitude: f64,
    /// Nominal amplitude of the disturbance d (its unit, kN·m for the vehicle).
    pub disturbance_amplitude: f64,
    /// Actuator limit |u| ≤ u_max (rad): imposed on the invariant ellipsoid of the nominal
    /// inputs in synthesis (METHOD.md §9), judged in campaigns, bounded by the certified budget.
    pub u_max: f64,
    /// Sideslip bound |β| ≤ β_max (rad) imposed on the same ellipsoid.
    pub sideslip_max: f64,
    /// Rates `a` (1/s) of the invariant ellipsoid tried; the design with the smallest γ is kept.
    pub invariance_rates: Vec<f64>,
    /// Synthesis method.
    pub method: PerformanceMethod,
    /// `[κ_min, κ_max]` of the gain search (rad of steer per rad/s of yaw rate, total).
    pub gain_range: [f64; 2],
    /// Impose the invariant ellipsoid of the nominal inputs with its rows (|u| ≤ u_max,
    /// |β| ≤ β_max, slip angles in the fit domain) in synthesis. On the vehicle's polytope the
    /// soft-tyre rule under the full nominal inputs makes the rows infeasible for every gain,
    /// so vehicle-afs leaves this off and states the certified budget afterwards instead.
    pub ellipsoid: bool,
    /// Compute the certified budget of the FTC loop after the design (METHOD.md §8b; a few
    /// seconds of LMI solves).
    pub certified_budget: bool,
}

impl Default for PerformanceSection {
    fn default() -> Self {
        Self {
            yaw_tracking: 1.0,
            sideslip: 10.0,
            effort: 1.0,
            steer_amplitude: 0.04,
            disturbance_amplitude: 1.5,
            u_max: 0.07,
            sideslip_max: 0.1,
            invariance_rates: vec![0.5, 1.0, 2.0, 4.0],
            method: PerformanceMethod::GainSearch,
            gain_range: [0.01, 3.0],
            ellipsoid: true,
            certified_budget: true,
        }
    }
}

impl PerformanceSection {
    fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("yaw_tracking", self.yaw_tracking),
            ("sideslip", self.sideslip),
            ("effort", self.effort),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name}: must be finite and ≥ 0, got {v}"));
            }
        }
        for (name, v) in [
            ("steer_amplitude", self.steer_amplitude),
            ("disturbance_amplitude", self.disturbance_amplitude),
            ("u_max", self.u_max),
            ("sideslip_max", self.sideslip_max),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name}: must be finite and > 0, got {v}"));
            }
        }
        if self.invariance_rates.is_empty()
            || self.invariance_rates.len() > 32
            || self
                .invariance_rates
                .iter()
                .any(|a| !(a.is_finite() && *a > 0.0))
        {
            return Err(format!(
                "invariance_rates: need 1 to 32 positive rates, got {:?}",
                self.invariance_rates
            ));
        }
        let [lo, hi] = self.gain_range;
        if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi > lo) {
            return Err(format!("gain_range: need 0 < low < high, got [{lo}, {hi}]"));
        }
        if self.yaw_tracking + self.sideslip + self.effort == 0.0 {
            return Err("every weight is 0: z would be empty".into());
        }
        Ok(())
    }
}

/// How the performance controller is found (METHOD.md §9).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum PerformanceMethod {
    /// Crusius–Trofino dual bounded-real LMIs (PDC gains per rule).
    CrusiusTrofino,
    /// A common gain `−κ [1/p … 1/p]` (every sensor alike), κ searched on `gain_range`, each
    /// candidate analysed by LMIs in a full Lyapunov matrix.
    GainSearch,
}

/// A whole case.
#[derive(Clone, Debug, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Case {
    /// Short name; the default output directory is `./tsftc-out/<name>/`.
    pub name: String,
    /// One line for reports.
    #[serde(default)]
    pub description: String,
    /// Vehicle parameters (Table 1).
    #[serde(default)]
    pub vehicle: VehicleParams,
    /// Tyre curve.
    #[serde(default)]
    pub tyre: TyreParams,
    /// T–S fit settings.
    #[serde(default)]
    pub fit: FitParams,
    /// A T–S model of one's own as the plant instead of the vehicle (issue 18); with it the
    /// vehicle's sections are refused and `[scenario]` is required.
    #[serde(default)]
    pub ts: Option<ts::TsSection>,
    /// Plant options.
    #[serde(default)]
    pub model: ModelSection,
    /// Observer design (METHOD.md §3).
    #[serde(default)]
    pub observer: synth::observer::ObserverOptions,
    /// Controller design (METHOD.md §5).
    #[serde(default)]
    pub controller: synth::controller::ControllerOptions,
    /// Performance synthesis (METHOD.md §9); absent: the paper's minimal-gain design.
    #[serde(default)]
    pub performance: Option<PerformanceSection>,
    /// Certificate (METHOD.md §6).
    #[serde(default)]
    pub certificate: CertificateSection,
    /// The simulated scenario; absent: the paper's (METHOD.md §7) for the case's sensors.
    #[serde(default)]
    pub scenario: Option<sim::run::Scenario>,
    /// Plant and integrator of the simulation.
    #[serde(default)]
    pub simulation: simulation::SimulationSection,
    /// Monte Carlo campaign (distributions, pass criteria); absent: the defaults, and `run`
    /// includes no campaign.
    #[serde(default, rename = "campaign")]
    pub campaign_section: Option<campaign::CampaignSection>,
    /// The campaign settings in force (the section, or the defaults).
    #[serde(skip)]
    pub campaign: campaign::CampaignSection,
    /// The ESC sensor cluster and its observer bank (issue 14); absent: none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bank: Option<bank::BankSection>,
    /// How the case was named: an embedded case's name or the absolute path of its file (what
    /// a printed command must repeat to find it again, from any directory); empty for a case
    /// built in code.
    #[serde(skip)]
    pub source: String,
}

impl Case {
    /// The operating range the design covers: `[model.range]`, or the nominal speed and
    /// friction as a range of one point.
    pub fn range_or_nominal(&self) -> vehicle::OperatingRange {
        self.model.range.clone().unwrap_or(vehicle::OperatingRange {
            speed: [self.vehicle.speed; 2],
            mu_peak: [self.tyre.mu_peak; 2],
        })
    }

    /// The scenario to simulate.
    pub fn scenario(&self) -> sim::run::Scenario {
        self.scenario
            .clone()
            .unwrap_or_else(|| simulation::paper_scenario(self.model.sensors))
    }
}

/// The embedded vehicle cases: `(name, TOML text)`.
pub const EMBEDDED: [(&str, &str); 4] = [
    (
        "vehicle-paper",
        include_str!("../../../../cases/vehicle-paper.toml"),
    ),
    (
        "vehicle-redundant",
        include_str!("../../../../cases/vehicle-redundant.toml"),
    ),
    (
        "vehicle-afs",
        include_str!("../../../../cases/vehicle-afs.toml"),
    ),
    (
        "vehicle-esc",
        include_str!("../../../../cases/vehicle-esc.toml"),
    ),
];

/// The embedded `[ts]` cases (a T–S model of their own as the plant): `(name, TOML text)`.
pub const EMBEDDED_TS: [(&str, &str); 3] = [
    (
        "pendulum-ts",
        include_str!("../../../../cases/pendulum-ts.toml"),
    ),
    (
        "pendulum-sector",
        include_str!("../../../../cases/pendulum-sector.toml"),
    ),
    (
        "three-tank",
        include_str!("../../../../cases/three-tank.toml"),
    ),
];

/// Every embedded case, the vehicle's first.
pub fn embedded() -> impl Iterator<Item = &'static (&'static str, &'static str)> {
    EMBEDDED.iter().chain(EMBEDDED_TS.iter())
}

/// The default case when none is given.
pub const DEFAULT_CASE: &str = "vehicle-paper";

impl Case {
    /// Parses and validates TOML text; `origin` names the file in messages.
    ///
    /// # Errors
    /// [`Error::Input`] naming the file, the section and the key.
    pub fn parse(origin: &str, text: &str) -> Result<Self, Error> {
        let toml_error = |e: toml::de::Error| {
            let mut msg = format!("{origin}: {}", e.to_string().trim_end());
            // a MODEL.json (analyze, synth) or a design.json handed where a case is expected
            if text.trim_start().starts_with('{') {
                msg = format!(
                    "{origin}: this looks like JSON (a MODEL.json or design.json?), but a case is \
                     TOML: put your matrices and memberships in a [ts] section (docs/guide/ts.md, \"Bring \
                     your own T–S model\"); `tsftc analyze` and `tsftc synth` take a MODEL.json"
                );
            }
            Error::Input(msg)
        };
        let raw: toml::Table = toml::from_str(text).map_err(toml_error)?;
        if raw.contains_key("ts") {
            if let Some(k) = ts::VEHICLE_SECTIONS.iter().find(|k| raw.contains_key(**k)) {
                return Err(Error::Input(format!(
                    "{origin}: [{k}] does not apply to a [ts] case (its plant is the T–S model of \
                     [ts]; a campaign is [ts.campaign]): remove it"
                )));
            }
            let plant = raw
                .get("simulation")
                .and_then(|s| s.get("plant"))
                .and_then(|p| p.as_str());
            let has_equations = raw.get("ts").and_then(|t| t.get("equations")).is_some();
            if plant == Some("nonlinear") && !has_equations {
                return Err(Error::Input(format!(
                    "{origin}: [simulation] plant = \"nonlinear\": this [ts] case has no \
                     [ts.equations]; its plant is the T–S model (plant = \"ts\", or leave the key out)"
                )));
            }
        }
        let case: Case = toml::from_str(text).map_err(toml_error)?;
        case.validated(origin)
    }

    /// Checks a case built or edited in code as [`Case::parse`] checks a file, and puts its
    /// campaign settings in force; `origin` names it in messages.
    ///
    /// # Errors
    /// [`Error::Input`] naming the section and key of the first value out of range.
    pub fn validated(self, origin: &str) -> Result<Self, Error> {
        let mut case = self;
        if case.name.trim().is_empty() || case.name.contains(['/', '\\']) {
            return Err(Error::Input(format!(
                "{origin}: name: must be a non-empty file-name-safe string"
            )));
        }
        if let Some(t) = &mut case.ts {
            t.derive_grid(origin)?;
            t.derive_sector(origin)?;
            t.derive_linearization(origin)?;
        }
        if let Some(t) = &case.ts {
            t.check_measured(origin, &t.model(origin)?)?;
            t.premise_map(origin)?;
            t.equation_plant(origin)?;
            t.validate_campaign(origin)?;
            if case.scenario.is_none() {
                return Err(Error::Input(format!(
                    "{origin}: [scenario]: a [ts] case needs its own scenario (x0 with one value \
                     per state, one fault signal per column of Df)"
                )));
            }
        }
        let section =
            |s: &str, e: vehicle::VehicleError| Error::Input(format!("{origin}: [{s}] {e}"));
        case.vehicle.validate().map_err(|e| section("vehicle", e))?;
        case.tyre.validate().map_err(|e| section("tyre", e))?;
        case.fit.validate().map_err(|e| section("fit", e))?;
        if let Some(perf) = &case.performance {
            perf.validate()
                .map_err(|e| Error::Input(format!("{origin}: [performance] {e}")))?;
        }
        if let Some(range) = &case.model.range {
            range
                .validate(case.vehicle.speed, case.tyre.mu_peak)
                .map_err(|e| section("model.range", e))?;
        }
        case.campaign =
            (case.campaign_section.clone().unwrap_or_default()).in_force(&case.vehicle, &case.tyre);
        case.campaign
            .validate()
            .map_err(|e| Error::Input(format!("{origin}: [campaign] {e}")))?;
        if !(case.certificate.margin.is_finite() && case.certificate.margin >= 0.0) {
            return Err(Error::Input(format!(
                "{origin}: [certificate] margin = {}: must be finite and ≥ 0",
                case.certificate.margin
            )));
        }
        if let Some(b) = &case.bank {
            b.validate()
                .map_err(|e| Error::Input(format!("{origin}: [bank] {e}")))?;
        }
        if !(case.model.disturbance_unit.is_finite() && case.model.disturbance_unit > 0.0) {
            return Err(Error::Input(format!(
                "{origin}: [model] disturbance_unit = {}: must be a positive finite number",
                case.model.disturbance_unit
            )));
        }
        Ok(case)
    }

    /// Values that are legal but implausible for a road vehicle (a speed in km/h where m/s is
    /// meant, say): one sentence each, naming the key, the value and the usual range. The case
    /// still runs; the command line prints these as warnings.
    pub fn plausibility_warnings(&self) -> Vec<String> {
        let v = &self.vehicle;
        let checks = [
            ("speed", v.speed, 1.0, 60.0, "m/s (60 m/s = 216 km/h)"),
            ("mass", v.mass, 400.0, 4000.0, "kg for a car"),
            (
                "yaw_inertia",
                v.yaw_inertia,
                300.0,
                10_000.0,
                "kg·m² for a car",
            ),
            ("a_f", v.a_f, 0.5, 3.0, "m"),
            ("a_r", v.a_r, 0.5, 3.0, "m"),
            (
                "mu_peak",
                self.tyre.mu_peak,
                0.05,
                1.5,
                "(ice to dry asphalt)",
            ),
        ];
        checks
            .iter()
            .filter(|(_, value, lo, hi, _)| value < lo || value > hi)
            .map(|(key, value, lo, hi, unit)| {
                let section = if *key == "mu_peak" { "tyre" } else { "vehicle" };
                format!(
                    "[{section}] {key} = {value} is outside the usual range {lo}–{hi} {unit}; check the unit"
                )
            })
            .collect()
    }

    /// Loads a case by path or by embedded name (`None`: the default case).
    ///
    /// ```
    /// let case = pipeline::case::Case::load(Some("vehicle-redundant"))?;
    /// assert_eq!(case.name, "vehicle-redundant");
    /// assert!(pipeline::case::Case::load(Some("no-such-case")).unwrap_err().is_bad_input());
    /// # Ok::<(), pipeline::Error>(())
    /// ```
    ///
    /// # Errors
    /// [`Error::Input`] when the file cannot be read or is not a valid case.
    pub fn load(arg: Option<&str>) -> Result<Self, Error> {
        let arg = arg.unwrap_or(DEFAULT_CASE);
        if let Some((name, text)) = embedded().find(|(n, _)| *n == arg) {
            let mut case = Self::parse(&format!("embedded case '{name}'"), text)?;
            case.source = name.to_string();
            return Ok(case);
        }
        let path = Path::new(arg);
        let text = std::fs::read_to_string(path).map_err(|e| {
            let names: Vec<&str> = embedded().map(|(n, _)| *n).collect();
            Error::Input(format!(
                "{arg}: cannot read ({e}); not an embedded case either (embedded: {})",
                names.join(", ")
            ))
        })?;
        let mut case = Self::parse(&path.display().to_string(), &text)?;
        // absolute, so that a printed command (a replay) works from any directory
        case.source = std::fs::canonicalize(path)
            .map_or_else(|_| arg.to_string(), |p| p.display().to_string());
        Ok(case)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_cases_parse_and_equal_the_defaults() {
        let c = Case::load(None).unwrap();
        assert_eq!(c.name, "vehicle-paper");
        assert_eq!(c.vehicle, VehicleParams::default());
        assert_eq!(c.tyre, TyreParams::default());
    }

    fn err(text: &str) -> String {
        match Case::parse("c.toml", text) {
            Err(Error::Input(s)) => s,
            other => panic!("expected an input error, got {other:?}"),
        }
    }

    #[test]
    fn bad_case_files_name_file_key_and_reason() {
        let e = err("name = \"x\"\n[vehicle]\nmasss = 1.0\n");
        assert!(e.contains("c.toml") && e.contains("masss"), "{e}");
        let e = err("description = \"no name\"\n");
        assert!(e.contains("name"), "{e}");
        let e = err("name = \"x\"\n[vehicle]\nmass = -1500.0\n");
        assert!(
            e.contains("[vehicle]") && e.contains("'mass'") && e.contains("positive"),
            "{e}"
        );
        let e = err("name = \"x\"\n[vehicle]\nmass = nan\n");
        assert!(e.contains("'mass'"), "{e}");
        let e = err("name = \"x\"\n[tyre]\nmu_peak = \"high\"\n");
        assert!(e.contains("mu_peak"), "{e}");
        let e = err("name = \"x\"\n[fit]\nsamples = 3\n");
        assert!(e.contains("samples"), "{e}");
        let e = err("name = \"x\"\n[model]\nsensors = \"three-gyros\"\n");
        assert!(e.contains("sensors") || e.contains("three-gyros"), "{e}");
    }
}
