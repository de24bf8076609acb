//! The simulated TAU drives on a (v)can bus, and the HIL test driver that runs the `Device` conformance suite
//! and a simple loop over `tau-can` against them.
//!
//! - [`SimDrive`]: the co-simulation's nonlinear plant ([`tau_sim::Plant`]) behind the CAN protocol: quantized
//!   encoder frames answering each SYNC, torques applied on receipt (ZOH), a drive-side watchdog, faults.
//! - [`fault`]: what can be injected from the command line.
//! - [`plant`]: the plant for a configuration and an optional co-simulation scenario (its hand and start).
//! - [`lockstep`]: serving the bus one plant period per SYNC, answer first (an emulated machine).
//! - [`hold`]: the HIL driver's control law, gravity compensation plus a soft joint-space PD.
//!
//! Not here: sockets (`tau-can`), the daemon's loop (`taud`, which the HIL tests run against these drives with
//! `--time-dilation`; the driver remains for the conformance suite and the tests that need a drifting hold).

mod drive;
pub mod fault;
pub mod hold;
pub mod lockstep;

pub use drive::{DriveEvent, DriveStats, FLOOD_ID, SimDrive};

use anyhow::{Context, Result};
use tau_dynamics::State;
use tau_protocol::Plan;
use tau_setup::{Scenario, Setup};
use tau_sim::{Hand, Plant, PlantSettings, Realism};

/// The plant the drives move: the configuration's model at the operating point (or the scenario's start), the
/// scenario's hand, encoder resolution from the CAN plan, no transport delay (the bus is the delay).
pub fn plant(setup: &Setup, scenario: Option<&Scenario>, plan: &Plan) -> Result<Plant> {
    let period_s = plan.spec().period_s;
    let origin = setup.origin();
    let (start_tcp, hand, sim) = match scenario {
        Some(s) => {
            let o = origin.position_m;
            (s.start_tcp(&origin), s.hand.to_world(&[o.x, o.y, o.z]), s.simulation.clone())
        }
        None => (origin, Hand::default(), tau_setup::scenario::Simulation::default()),
    };
    let start = State::at_rest(setup.model.platform_pose(&start_tcp));
    let settings = PlantSettings {
        period_s,
        substeps: tau_sim::substeps_for(period_s, sim.substeps, &hand),
        counts_per_rev: std::array::from_fn(|j| plan.axes()[j].counts_per_rev),
        torque_nm_max: setup.config.torque_nm_max,
        realism: Realism {
            quantization: sim.quantization,
            transport_delay: false,
            torque_saturation: sim.torque_saturation,
        },
    };
    let p = Plant::new(setup.model.clone(), settings, start, hand);
    p.encoders().context("the start pose has no joint angles")?;
    Ok(p)
}
