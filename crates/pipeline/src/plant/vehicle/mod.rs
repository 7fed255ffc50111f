//! The single-track vehicle with magic-formula tyres as a plant (METHOD.md §1, §7): its front end
//! is the tyre fit and the fitted T–S model ([`fit`]), its own synthesis the performance design and
//! certified budget of `[performance]` ([`performance`]); it is simulated as the nonlinear car
//! (or the fitted model with `[simulation] plant = "ts"`), drawn for a campaign by [`draw`], and
//! judged by [`physics`]. Its sensors are the gyros of `[model]`, or with `[bank]` the ESC cluster
//! (two gyros and a lateral accelerometer, `vehicle::esc_outputs`).

pub mod draw;
pub mod fit;
pub mod performance;
pub mod physics;
pub mod report;

pub use draw::PARAM_NAMES;
pub use fit::FitOutcome;
pub use physics::{ClusterSensors, VehicleDynamics, VehiclePhysics, METRICS, SPIN_BETA};
pub use vehicle::{SingleTrack, TyreParams};

use crate::case::campaign::FaultKind;
use crate::case::Case;
use crate::design::{design_back_end, DesignFile, Timings};
use crate::plant::{Criterion, Draw, Instance};
use crate::Error;
use nalgebra::DMatrix;
use sim::run::{Scenario, Trace, TsPlant};
use sim::trace::Signals;
use std::collections::BTreeMap;
use synth::certificate::LoopData;
use synth::controller::{design_controller_robust, ControllerDesign};
use synth::descriptor::{Plant, RuleOutputs};
use synth::observer::ObserverDesign;
use vehicle::VehicleParams;

/// The vehicle after its front end: the tyre fit, the car and its T–S model.
pub struct Vehicle {
    /// The fit stage (the nominal car, the tyre fit, the T–S model and its vertices).
    pub fit: FitOutcome,
}

/// The vehicle's front end: the tyre fit (METHOD.md §7).
///
/// # Errors
/// As [`fit::run_fit`].
pub fn front_end(case: &Case) -> Result<Vehicle, Error> {
    Ok(Vehicle {
        fit: fit::run_fit(case)?,
    })
}

/// The vehicle's premise (front slip) contains the steer input and is never measured by the
/// sensors: a design file that claims a measured premise (METHOD.md §6a) is not the vehicle's.
///
/// # Errors
/// [`Error::Input`] naming `origin`.
pub fn refuse_measured_premise(design: &DesignFile, origin: &str) -> Result<(), Error> {
    if design.measured_premise.is_some() {
        return Err(Error::Input(format!(
            "{origin}: the design claims a measured premise (METHOD.md §6a), which the vehicle's premise (front slip, with the steer input) cannot be"
        )));
    }
    Ok(())
}

/// The fault channels of the loop that runs: the columns of `[model]`'s D_f, or one per sensor
/// of the ESC cluster.
fn fault_channels(case: &Case, fit: &FitOutcome) -> usize {
    if case.bank.is_some() {
        3
    } else {
        fit.ts.fitted.s()
    }
}

impl Vehicle {
    /// fit → observer (METHOD.md §3) → controller (§5: Crusius–Trofino, or the performance
    /// synthesis of `[performance]`, §9) → certificates (§6) → the certified budget (§8b), by the
    /// stages every plant shares ([`design_back_end`]).
    ///
    /// # Errors
    /// The first stage that fails: an infeasible or unverified LMI, bad dimensions.
    pub fn design(&self, case: &Case) -> Result<DesignFile, Error> {
        let fit = &self.fit;
        let timings = Timings {
            fit_s: fit.report.fit_seconds,
            ..Default::default()
        };
        let plant = Plant::from_ts(&fit.ts.fitted, &fit.ts.uncertain_vertices)?;
        let controller = |plant: &Plant| match &case.performance {
            None => Ok((
                design_controller_robust(
                    &plant.a,
                    &plant.b,
                    &fit.ts.uncertain_vertices,
                    &plant.c,
                    &case.controller,
                )?,
                None,
            )),
            Some(section) => {
                let designed = performance::best_performance_design(case, section, fit, plant)?;
                Ok((designed.controller, Some(designed.summary)))
            }
        };
        let budget =
            |loop_data: &LoopData, observer: &ObserverDesign, ctrl: &ControllerDesign| match &case
                .performance
            {
                Some(section) if section.certified_budget => Ok(Some(
                    performance::certified_budget(case, section, fit, loop_data, observer, ctrl)?,
                )),
                _ => Ok(None),
            };
        let mut design = design_back_end(case, plant, timings, controller, budget, None)?;
        design.operating_range = case.model.range.clone();
        Ok(design)
    }

    /// β (rad), r (rad/s); the steer (rad); the yaw-moment disturbance (kN·m); the gyros'
    /// faults (rad/s) and, on the ESC cluster, the accelerometer's in its a_y/U_0 unit.
    pub fn signals(&self, case: &Case) -> Signals {
        let s = fault_channels(case, &self.fit);
        let faults: Vec<&str> = (0..s)
            .map(|k| if k == 2 { "U0 rad/s" } else { "rad/s" })
            .collect();
        Signals::new(
            &[("beta", "rad"), ("r", "rad/s")],
            &faults,
            &["rad"],
            &["kN·m"],
        )
    }

    /// The case's car and scenario (on the ESC cluster the scenario's faults are on gyro 1 by
    /// `[model]`, none on gyro 2 and the accelerometer).
    ///
    /// # Errors
    /// None today; the signature is the plant seam's.
    pub fn nominal(&self, case: &Case) -> Result<Draw, Error> {
        let mut scenario = case.scenario();
        let s = fault_channels(case, &self.fit);
        scenario
            .faults
            .resize(s, sim::signal::Signal::Constant { value: 0.0 });
        Ok(Draw {
            params: Vec::new(),
            fault: FaultKind::Paper,
            fault_window: nominal_window(&scenario),
            scenario,
            instance: Instance::Vehicle {
                car: self.fit.vehicle.clone(),
                tyre: case.tyre.clone(),
                as_ts: case.simulation.plant == crate::case::simulation::PlantChoice::Ts,
            },
        })
    }

    /// The draw of the stream `seed` ([`draw::sample_run`]): always the nonlinear car.
    ///
    /// # Errors
    /// [`Error::Input`] when the sampled car is invalid.
    pub fn draw(&self, case: &Case, seed: u64) -> Result<Draw, Error> {
        let s = fault_channels(case, &self.fit);
        let sampled = draw::sample_run(case, &case.campaign, seed, s);
        let car = SingleTrack::new(&sampled.vehicle, &sampled.tyre, case.model.disturbance_unit)
            .map_err(|e| Error::Input(format!("campaign draw: the sampled car is invalid: {e}")))?;
        let channel = (sampled.params[10].round().max(1.0) as usize).min(s) - 1;
        let fault_window =
            (sampled.fault != FaultKind::None).then_some(crate::plant::FaultWindow {
                channel,
                onset: sampled.params[12],
                duration: sampled.params[13],
            });
        Ok(Draw {
            params: sampled.params,
            fault: sampled.fault,
            fault_window,
            scenario: sampled.scenario,
            instance: Instance::Vehicle {
                car,
                tyre: sampled.tyre,
                as_ts: false,
            },
        })
    }

    /// A campaign loop's metrics ([`physics::campaign_metrics`]).
    pub fn campaign_metrics(
        &self,
        _case: &Case,
        trace: &Trace,
        reference: Option<&Trace>,
    ) -> BTreeMap<String, f64> {
        physics::campaign_metrics(trace, reference)
    }

    /// The physics verdict of a loop on a draw: the lateral acceleration from the simulated
    /// plant's own right-hand side.
    pub fn physics(&self, case: &Case, draw: &Draw, trace: &Trace) -> VehiclePhysics {
        let signals = self.signals(case);
        let Instance::Vehicle { car, tyre, as_ts } = &draw.instance else {
            return physics::verdict(case, trace, f64::NAN, case.tyre.mu_peak);
        };
        let speed = car.params.speed;
        let max_ay = if *as_ts {
            let plant = TsPlant {
                model: &self.fit.ts.fitted,
                premise: &self.fit.vehicle,
            };
            physics::max_lateral_acceleration(&plant, trace, &signals, speed)
        } else {
            physics::max_lateral_acceleration(&VehicleDynamics(car), trace, &signals, speed)
        };
        physics::verdict(case, trace, max_ay, tyre.mu_peak)
    }

    /// What differs between the plant a design was made for and this one (sensors `C`, fault
    /// channels `D_f`, disturbance input `B_d`, dimensions, or the rule matrices, which change
    /// with the vehicle parameters and the tyre fit); `None` when they agree to 1e-9 relative.
    ///
    /// # Errors
    /// Synthesis errors building this plant's matrices.
    pub fn design_mismatch(&self, design: &DesignFile) -> Result<Option<String>, Error> {
        let fit = &self.fit;
        let ours = Plant::from_ts(&fit.ts.fitted, &fit.ts.uncertain_vertices)?;
        let theirs = &design.plant;
        let close = |a: &DMatrix<f64>, b: &DMatrix<f64>| {
            a.shape() == b.shape() && (a - b).amax() <= 1e-9 * a.amax().max(b.amax()).max(1.0)
        };
        let shape = |m: &DMatrix<f64>| format!("{}×{}", m.nrows(), m.ncols());
        if theirs.a.len() != ours.a.len() {
            return Ok(Some(format!(
                "rules: the design has {}, the case {}",
                theirs.a.len(),
                ours.a.len()
            )));
        }
        for (what, d, c) in [
            ("sensors (C)", &theirs.c, &ours.c),
            ("fault channels (D_f)", &theirs.df, &ours.df),
            ("disturbance input (B_d)", &theirs.bd, &ours.bd),
        ] {
            if !close(d, c) {
                return Ok(Some(format!(
                    "{what}: the design's is {} {:?}, the case's {} {:?}",
                    shape(d),
                    d.as_slice(),
                    shape(c),
                    c.as_slice()
                )));
            }
        }
        for (name, theirs, ours) in [("A", &theirs.a, &ours.a), ("B", &theirs.b, &ours.b)] {
            for (j, (d, c)) in theirs.iter().zip(ours).enumerate() {
                if !close(d, c) {
                    return Ok(Some(format!(
                        "vehicle parameters or tyre fit: {name}_{} differs (design {:?}, case {:?})",
                        j + 1,
                        d.as_slice(),
                        c.as_slice()
                    )));
                }
            }
        }
        Ok(None)
    }

    /// The bank's plant of a `[bank]` case: the fitted T–S model with the ESC cluster's
    /// outputs (METHOD.md §3d), and the accelerometer's scale U_0.
    ///
    /// # Errors
    /// When the plant matrices are inconsistent.
    pub fn cluster_plant(&self, case: &Case) -> Result<(Plant, f64), Error> {
        let fit = &self.fit;
        let esc = vehicle::esc_outputs(
            &fit.vehicle,
            &fit.fit,
            &case.fit.stiffness_deviation,
            case.model.range.as_ref(),
        );
        let base = Plant::from_ts(&fit.ts.fitted, &fit.ts.uncertain_vertices)?;
        // D_f is a placeholder: every hypothesis brings its own (synth::bank).
        let plant = Plant::new(
            base.a.clone(),
            base.b.clone(),
            esc.c.clone(),
            base.bd.clone(),
            synth::bank::columns_of_identity(3, &[0]),
            Some(base.vertices.clone()),
        )?
        .with_outputs(RuleOutputs {
            c: esc.c_rules,
            d: esc.d_rules,
            vertex_c: esc.c_vertices,
            vertex_d: esc.d_vertices,
        })?;
        Ok((plant, esc.scale))
    }
}

/// The fault of the nominal scenario: the first channel whose fault is non-zero, from the first
/// time it is (sampled at 1 ms) to the end; `None` without one.
pub fn nominal_window(s: &Scenario) -> Option<crate::plant::FaultWindow> {
    let c = s
        .compile(
            s.x0.len(),
            s.known_input.len(),
            s.disturbance.len(),
            s.faults.len(),
        )
        .ok()?;
    let (mut k, mut d, mut f) = (
        vec![0.0; s.known_input.len()],
        vec![0.0; s.disturbance.len()],
        vec![0.0; s.faults.len()],
    );
    let mut t = 0.0;
    while t <= s.duration {
        c.signals_at(t, t, &mut k, &mut d, &mut f);
        if let Some(channel) = f.iter().position(|v| *v != 0.0) {
            return Some(crate::plant::FaultWindow {
                channel,
                onset: t,
                duration: s.duration - t,
            });
        }
        t += 1e-3;
    }
    None
}

/// The criteria of `[campaign.pass]`.
pub fn criteria(case: &Case) -> Vec<Criterion> {
    physics::criteria(case)
}

/// Whether a draw is inside the design's certified budget (METHOD.md §8b): its car in the
/// design's range and otherwise the case's, the scenario's initial state, and the peaks of the
/// driver's steer and the disturbance within the certified amplitudes. `None` without a budget,
/// or when the loop that runs is not the one the budget certifies (a `[bank]` case runs the
/// bank's FTC law; the budget is of the loop on the case's own observer).
pub fn inside_budget(case: &Case, design: &DesignFile, draw: &Draw) -> Option<bool> {
    let b = design.certified_budget.as_ref()?;
    if design.bank.is_some() {
        return None;
    }
    let Instance::Vehicle { car, tyre, .. } = &draw.instance else {
        return Some(false);
    };
    let v = &car.params;
    let range = case.range_or_nominal();
    let (speed, mu) = (range.speed, range.mu_peak);
    let in_range =
        (speed[0]..=speed[1]).contains(&v.speed) && (mu[0]..=mu[1]).contains(&tyre.mu_peak);
    // everything the design does not cover must be the case's own
    let nominal = VehicleParams {
        speed: v.speed,
        ..case.vehicle.clone()
    } == *v
        && tyre.shape_c == case.tyre.shape_c
        && tyre.curvature_e == case.tyre.curvature_e
        && draw.scenario.x0 == case.scenario().x0;
    Some(in_range && nominal && b.contains_scenario(&draw.scenario))
}
