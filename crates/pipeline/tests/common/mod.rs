//! Helpers the integration tests share.
#![allow(dead_code)]

use pipeline::plant::ts::TsPhysics;
use pipeline::plant::Physics;
use pipeline::simulate::SimOutcome;

/// The physics of a `[ts]` case's run `name`.
pub fn ts_run<'a>(sim: &'a SimOutcome, name: &str) -> &'a TsPhysics {
    match &sim.runs[name].physics {
        Physics::Ts(p) => p,
        Physics::Vehicle(_) => panic!("run {name} is a vehicle's"),
    }
}
