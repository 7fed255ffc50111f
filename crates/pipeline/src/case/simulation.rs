//! `[simulation]`: which plant and integrator simulate the case, and the paper's scenario
//! (METHOD.md §7) used when a case has no `[scenario]`.

use serde::{Deserialize, Serialize};
use sim::run::Scenario;
use sim::signal::{End, Piece, Signal};
use vehicle::Sensors;

/// `[simulation]`: which plant and integrator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields, default)]
pub struct SimulationSection {
    /// "nonlinear" (the single-track model with magic-formula tyres) or "ts" (the T–S model).
    pub plant: PlantChoice,
    /// Integrator.
    pub integrator: IntegratorChoice,
    /// Relative tolerance of the adaptive integrator.
    pub rtol: f64,
    /// Absolute tolerance of the adaptive integrator.
    pub atol: f64,
    /// Sample period of the adaptive integrator's traces (s); absent: the scenario step. A
    /// coarser grid lets dp45 take long steps between switch times.
    pub sample: Option<f64>,
}

impl Default for SimulationSection {
    fn default() -> Self {
        Self {
            plant: PlantChoice::Nonlinear,
            integrator: IntegratorChoice::Rk4,
            rtol: 1e-9,
            atol: 1e-12,
            sample: None,
        }
    }
}

/// Plant choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum PlantChoice {
    /// Nonlinear vehicle.
    Nonlinear,
    /// The T–S model itself.
    Ts,
}

/// Integrator choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum IntegratorChoice {
    /// Fixed-step RK4 at the scenario step.
    Rk4,
    /// Dormand–Prince 5(4) at `rtol`, sampled at the scenario step.
    Dp45,
}

fn piece(from: f64, to: f64, to_end: End, expr: &str) -> Piece {
    Piece {
        from,
        to,
        from_end: End::Closed,
        to_end,
        signal: Box::new(Signal::Formula { expr: expr.into() }),
    }
}

/// The paper's scenario (METHOD.md §7): steer sine, disturbance trapezoids, faults (41).
pub fn paper_scenario(sensors: Sensors) -> Scenario {
    let f1 = Signal::Piecewise {
        pieces: vec![piece(3.0, 10.0, End::Closed, "0.3*sin(t+2)*exp(t/5)")],
    };
    let f2 = Signal::Piecewise {
        pieces: vec![
            piece(12.0, 15.0, End::Open, "0.1*(t-1)"),
            piece(15.0, 18.0, End::Open, "0.01*(t-1)"),
        ],
    };
    let faults = match sensors {
        Sensors::PaperTwoGyros => vec![f1, f2],
        Sensors::RedundantGyro1 => vec![Signal::Sum {
            terms: vec![f1, f2],
        }],
    };
    Scenario {
        duration: 20.0,
        step: 1e-3,
        x0: vec![0.01, 0.05],
        known_input: vec![Signal::Sine {
            amplitude: 0.04,
            frequency_hz: 0.25,
            on: 1.0,
            off: 19.0,
            ramp: 1.0,
        }],
        disturbance: vec![Signal::Sum {
            terms: vec![
                Signal::Trapezoid {
                    level: 1.5,
                    start: 5.0,
                    end: 7.0,
                    ramp: 0.5,
                },
                Signal::Trapezoid {
                    level: -1.0,
                    start: 13.0,
                    end: 14.0,
                    ramp: 0.25,
                },
            ],
        }],
        faults,
        stuck: Vec::new(),
    }
}
