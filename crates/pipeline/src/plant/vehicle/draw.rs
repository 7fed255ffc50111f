//! A campaign's draw of the vehicle (METHOD.md §7): the car (μ, U, m, J, C, E), the manoeuvre (the
//! driver's steer and the disturbance scaled and shifted in time, exactly for every signal kind)
//! and the fault (kind, channel, size, onset, duration), from the run's own random stream.

use crate::case::campaign::{CampaignSection, FaultKind};
use crate::case::Case;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use sim::run::{Scenario, Stuck};
use sim::signal::{End, Piece, Signal};
use vehicle::{TyreParams, VehicleParams};

/// Names of the sampled parameters (runs.csv columns).
pub const PARAM_NAMES: [&str; 14] = [
    "mu_peak",
    "speed",
    "mass",
    "yaw_inertia",
    "shape_c",
    "curvature_e",
    "disturbance_scale",
    "disturbance_shift",
    "steer_scale",
    "steer_shift",
    "fault_channel",
    "fault_magnitude",
    "fault_onset",
    "fault_duration",
];

/// `t` replaced by `(t − shift)` in a formula, so the formula is delayed by `shift` seconds;
/// only the variable `t` is replaced, never a `t` inside a name such as `sqrt`.
fn delayed_formula(expr: &str, shift: f64) -> String {
    let arg = if shift >= 0.0 {
        format!("(t-{shift})")
    } else {
        format!("(t+{})", -shift)
    };
    let chars: Vec<char> = expr.chars().collect();
    let name_char = |c: Option<&char>| c.is_some_and(|c| c.is_alphanumeric() || *c == '_');
    let mut out = String::with_capacity(expr.len() + 16);
    for (i, c) in chars.iter().enumerate() {
        let before = if i == 0 { None } else { chars.get(i - 1) };
        if *c == 't' && !name_char(before) && !name_char(chars.get(i + 1)) {
            out += &arg;
        } else {
            out.push(*c);
        }
    }
    out
}

/// `scale · s(t − shift)`: the signal scaled and delayed by `shift` seconds, exactly, for every
/// kind (a formula by substitution of t; white noise is stationary, so it is only scaled).
fn transformed(s: &Signal, shift: f64, scale: f64) -> Signal {
    match s {
        Signal::Constant { value } => Signal::Constant {
            value: value * scale,
        },
        Signal::Step { at, before, after } => Signal::Step {
            at: at + shift,
            before: before * scale,
            after: after * scale,
        },
        Signal::Ramp { from, slope } => Signal::Ramp {
            from: from + shift,
            slope: slope * scale,
        },
        Signal::Sine {
            amplitude,
            frequency_hz,
            on,
            off,
            ramp,
        } => Signal::Sine {
            amplitude: amplitude * scale,
            frequency_hz: *frequency_hz,
            on: on + shift,
            off: off + shift,
            ramp: *ramp,
        },
        Signal::Trapezoid {
            level,
            start,
            end,
            ramp,
        } => Signal::Trapezoid {
            level: level * scale,
            start: start + shift,
            end: end + shift,
            ramp: *ramp,
        },
        Signal::Piecewise { pieces } => Signal::Piecewise {
            pieces: pieces
                .iter()
                .map(|p| Piece {
                    from: p.from + shift,
                    to: p.to + shift,
                    from_end: p.from_end,
                    to_end: p.to_end,
                    signal: Box::new(transformed(&p.signal, shift, scale)),
                })
                .collect(),
        },
        Signal::Formula { expr } => {
            let delayed = if shift == 0.0 {
                expr.clone()
            } else {
                delayed_formula(expr, shift)
            };
            Signal::Formula {
                expr: if scale == 1.0 {
                    delayed
                } else {
                    format!("{scale}*({delayed})")
                },
            }
        }
        Signal::Noise { std, seed, hold } => Signal::Noise {
            std: std * scale.abs(),
            seed: *seed,
            hold: *hold,
        },
        Signal::Sum { terms } => Signal::Sum {
            terms: terms.iter().map(|t| transformed(t, shift, scale)).collect(),
        },
    }
}

fn window(from: f64, to: f64, signal: Signal) -> Signal {
    Signal::Piecewise {
        pieces: vec![Piece {
            from,
            to,
            from_end: End::Closed,
            to_end: End::Open,
            signal: Box::new(signal),
        }],
    }
}

/// The sampled plant and scenario of a run.
pub struct Sampled {
    /// In the order of [`PARAM_NAMES`].
    pub params: Vec<f64>,
    /// The fault kind drawn.
    pub fault: FaultKind,
    /// The car's parameters.
    pub vehicle: VehicleParams,
    /// Its tyres.
    pub tyre: TyreParams,
    /// The scenario.
    pub scenario: Scenario,
}

/// Samples the plant and scenario of the stream `seed` with `s` fault channels (the ESC
/// cluster's faults go to any of its three sensors).
pub fn sample_run(case: &Case, c: &CampaignSection, seed: u64, s: usize) -> Sampled {
    let mut rng = StdRng::seed_from_u64(seed);
    // A fixed distribution draws nothing, so adding the steering's (fixed by default) keeps
    // every earlier campaign's random stream.
    let params: Vec<f64> = c
        .distributions(&case.vehicle, &case.tyre)
        .iter()
        .map(|(_, d)| d.sample(&mut rng))
        .collect();
    let fault = c.fault_kinds[rng.random_range(0..c.fault_kinds.len())];
    let vehicle = VehicleParams {
        speed: params[1],
        mass: params[2],
        yaw_inertia: params[3],
        ..case.vehicle.clone()
    };
    let tyre = TyreParams {
        mu_peak: params[0],
        shape_c: params[4],
        curvature_e: params[5],
    };
    let mut scenario = case.scenario();
    scenario.disturbance = scenario
        .disturbance
        .iter()
        .map(|d| transformed(d, params[7], params[6]))
        .collect();
    if params[8] != 1.0 || params[9] != 0.0 {
        scenario.known_input = scenario
            .known_input
            .iter()
            .map(|d| transformed(d, params[9], params[8]))
            .collect();
    }
    let channel = (params[10].round().max(1.0) as usize).min(s) - 1;
    let (mag, on, dur) = (params[11], params[12], params[13]);
    let zero = Signal::Constant { value: 0.0 };
    if fault != FaultKind::Paper {
        scenario.faults = vec![zero.clone(); s];
    }
    let f = match fault {
        FaultKind::Paper | FaultKind::None | FaultKind::Stuck => None,
        FaultKind::Bias => Some(window(on, on + dur, Signal::Constant { value: mag })),
        FaultKind::Drift => Some(window(
            on,
            on + dur,
            Signal::Ramp {
                from: on,
                slope: mag / dur,
            },
        )),
        FaultKind::Noise => Some(window(
            on,
            on + dur,
            Signal::Noise {
                std: mag / 3.0,
                seed,
                hold: scenario.step,
            },
        )),
        FaultKind::Intermittent => Some(Signal::Sum {
            terms: (0..3)
                .map(|k| {
                    window(
                        on + k as f64 * dur / 3.0,
                        on + (k as f64 + 0.4) * dur / 3.0,
                        Signal::Constant { value: mag },
                    )
                })
                .collect(),
        }),
    };
    if let Some(f) = f {
        scenario.faults[channel] = f;
    }
    if fault == FaultKind::Stuck {
        scenario.stuck = vec![Stuck {
            sensor: channel + 1,
            from: on,
            to: on + dur,
        }];
    }
    Sampled {
        params,
        fault,
        vehicle,
        tyre,
        scenario,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::stream_seed;

    fn value(s: &Signal, t: f64) -> f64 {
        s.compile().expect("a valid signal").value(t)
    }

    #[test]
    fn a_transformed_signal_is_the_scaled_and_delayed_signal_for_every_kind() {
        let formula = |e: &str| Signal::Formula { expr: e.into() };
        let signals = vec![
            Signal::Constant { value: 0.3 },
            Signal::Step {
                at: 4.0,
                before: -1.0,
                after: 2.0,
            },
            Signal::Ramp {
                from: 3.0,
                slope: 0.2,
            },
            Signal::Sine {
                amplitude: 0.04,
                frequency_hz: 0.25,
                on: 1.0,
                off: 12.0,
                ramp: 1.0,
            },
            Signal::Trapezoid {
                level: 1.5,
                start: 5.0,
                end: 7.0,
                ramp: 0.5,
            },
            // `t` inside `sqrt` and `exp` must stay; only the variable is delayed
            formula("0.3*sin(t+2)*exp(t/5)+sqrt(t+1)"),
            crate::case::simulation::paper_scenario(vehicle::Sensors::RedundantGyro1).faults[0]
                .clone(),
            Signal::Sum {
                terms: vec![formula("t*t"), Signal::Constant { value: 1.0 }],
            },
        ];
        for s in &signals {
            for (shift, scale) in [(0.7, 1.3), (-0.4, 0.5), (0.0, 2.0), (1.1, 1.0)] {
                let moved = transformed(s, shift, scale);
                // sample times off every switch time of the signals above
                for k in 0..40 {
                    let t = 1.013 + 0.357 * k as f64;
                    let (a, b) = (value(&moved, t), scale * value(s, t - shift));
                    assert!(
                        (a - b).abs() <= 1e-12 * (1.0 + b.abs()),
                        "{s:?} shift {shift} scale {scale} at t = {t}: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn sampled_plants_are_centred_on_the_case_vehicle() {
        let mut case = Case::load(None).unwrap();
        // the paper's car: exactly the distributions used before they became relative
        let c = &case.campaign;
        assert_eq!(
            c.mass,
            Some(crate::case::campaign::Dist::Uniform {
                low: 1400.0,
                high: 1650.0
            })
        );
        assert_eq!(
            c.speed,
            Some(crate::case::campaign::Dist::Normal {
                mean: 20.0,
                std: 1.5,
                low: Some(16.0),
                high: Some(24.0)
            })
        );
        assert_eq!(
            c.yaw_inertia,
            Some(crate::case::campaign::Dist::Uniform {
                low: 2800.0,
                high: 3300.0
            })
        );
        assert_eq!(
            c.mu_peak,
            Some(crate::case::campaign::Dist::Uniform {
                low: 0.7,
                high: 1.0
            })
        );
        // a heavier, faster car on a wetter road is sampled around itself
        case.vehicle.mass = 1800.0;
        case.vehicle.yaw_inertia = 3600.0;
        case.vehicle.speed = 25.0;
        case.tyre.mu_peak = 0.8;
        case.campaign_section = None;
        let case = case.validated("test").unwrap();
        for i in 0..300 {
            let s = sample_run(&case, &case.campaign, stream_seed(3, i), 2);
            let [mu, speed, mass, yaw] = [s.params[0], s.params[1], s.params[2], s.params[3]];
            assert!((0.56..=0.8).contains(&mu), "μ {mu}");
            assert!((20.0..=30.0).contains(&speed), "U {speed}");
            assert!((1680.0..=1980.0).contains(&mass), "m {mass}");
            assert!((3360.0..=3960.0).contains(&yaw), "J {yaw}");
            assert_eq!((s.vehicle.mass, s.tyre.mu_peak), (mass, mu));
            // the steering is the scenario's unless asked
            assert_eq!(
                format!("{:?}", s.scenario.known_input),
                format!("{:?}", case.scenario().known_input)
            );
        }
    }
}
