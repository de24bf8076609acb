//! The daemon's in-process simulated device (`[device] kind = "sim"`) and its control cycle, built from the
//! configuration: the model and the hash-checked gains through `tau_cosim::Setup` (redesigned at start-up when
//! the scenario sets its own LQR weights, exactly as `tau cosim` does), the optional scenario of
//! `[device.sim] scenario` (hand, start pose, walls, contact thresholds, velocity filter), `[device.sim]`'s own
//! keys over the scenario's `[simulation]`, and `[[wall]]` over the scenario's walls. Everything here runs
//! before the first cycle.
//!
//! Not here: the cycle function (`haptic.rs`), the plant (`tau-sim`), the co-simulation loop (`tau-cosim`).

use nalgebra::Vector3;
use tau_config::DeviceSettings;
use tau_cosim::{Scenario, Setup};
use tau_cycle::Cycle;
use tau_dynamics::State;
use tau_haptics::Wall;
use tau_kinematics::Pose;
use tau_sim::{Hand, Plant, PlantSettings, Realism, SimDevice};

use crate::config::DaemonConfig;
use crate::haptic::HapticCycle;

/// The simulated device and the cycle that drives it.
pub struct SimRig {
    /// The simulated TAU behind the `Device` boundary.
    pub device: SimDevice,
    /// The control cycle.
    pub cycle: HapticCycle,
    /// The walls rendered (world frame).
    pub walls: Vec<Wall>,
    /// The scenario it was built from, if any.
    pub scenario: Option<Scenario>,
}

/// Why the simulated device could not be built (the message names the file and what to fix).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct SimError(pub String);

impl SimRig {
    /// The true penetration of the simulated TCP into the deepest wall (m, positive inside); `None` without walls.
    pub fn true_penetration_m(device: &SimDevice, walls: &[Wall]) -> Option<f64> {
        let tcp = device.plant().tcp().position_m;
        walls.iter().map(|w| w.penetration_m(&tcp)).reduce(f64::max)
    }
}

/// Builds the simulated device and the cycle from a validated configuration.
pub fn build(cfg: &DaemonConfig) -> Result<SimRig, SimError> {
    let DeviceSettings::Sim(dev) = &cfg.tau.daemon.device else {
        return Err(SimError("the simulated device needs [device] kind = \"sim\"".into()));
    };
    let scenario = match &dev.scenario {
        Some(path) => Some(Scenario::load(path).map_err(|e| SimError(format!("[device.sim] scenario: {e}")))?),
        None => None,
    };
    let Control { setup, gains, walls, origin, sim } = control(cfg, scenario.as_ref())?;
    let period_s = cfg.period_ns as f64 * 1e-9;
    let offset = |o: [f64; 3]| origin.position_m + Vector3::from(o);
    let start_offset_m = scenario.as_ref().map_or([0.0; 3], |s| s.start_offset_m);
    let start_tcp = Pose::new(offset(start_offset_m), origin.orientation);
    let hand = scenario.as_ref().map_or_else(Hand::default, |s| s.hand.to_world(&origin.position_m.into()));

    // Keep the integration step at STEP_S_MAX or finer whatever the period (as the co-simulator does).
    let substeps = dev.substeps.unwrap_or(sim.substeps).max((period_s / tau_cosim::STEP_S_MAX - 1e-9).ceil() as u32);
    let settings = PlantSettings {
        period_s,
        substeps,
        counts_per_rev: [dev.counts_per_rev.unwrap_or(sim.counts_per_rev); 6],
        torque_nm_max: cfg.tau.torque_nm_max,
        realism: Realism {
            quantization: dev.quantization.unwrap_or(sim.quantization),
            transport_delay: dev.transport_delay.unwrap_or(sim.transport_delay),
            torque_saturation: dev.torque_saturation.unwrap_or(sim.torque_saturation),
        },
    };
    let model = setup.model.clone();
    let plant = Plant::new(model.clone(), settings, State::at_rest(model.platform_pose(&start_tcp)), hand);
    let q0 = plant.encoders().map_err(|e| SimError(format!("the simulated device's start pose: {e}")))?;
    let contact = scenario.as_ref().and_then(|s| s.contact).map(|c| c.config()).unwrap_or_default();
    let cycle = Cycle::build(model, &walls, contact, &gains, sim.estimator_kind(), &q0, &start_tcp)
        .map_err(|e| SimError(format!("the control cycle: {e}")))?;
    Ok(SimRig { device: SimDevice::new(plant), cycle: HapticCycle::new(cycle, start_tcp), walls, scenario })
}

/// What every device's control cycle is built from: the model and gains (`tau_cosim::Setup`, redesigned for the
/// loop period and the scenario's weights), the walls (`[[wall]]`, else the scenario's), the operating point.
pub(crate) struct Control {
    /// The model and the hash-checked gain file.
    pub setup: Setup,
    /// The gains for this period and these weights.
    pub gains: tau_cycle::Tuning,
    /// The walls rendered (world frame).
    pub walls: Vec<Wall>,
    /// The operating point.
    pub origin: Pose,
    /// The scenario's `[simulation]` (defaults without one): estimator, weight overrides, plant realism.
    pub sim: tau_cosim::Simulation,
}

/// Builds the [`Control`] parts from the configuration and the optional scenario.
pub(crate) fn control(cfg: &DaemonConfig, scenario: Option<&Scenario>) -> Result<Control, SimError> {
    let setup = Setup::load(&cfg.tau.source).map_err(|e| SimError(e.to_string()))?;
    let period_s = cfg.period_ns as f64 * 1e-9;
    let sim = scenario.map(|s| s.simulation.clone()).unwrap_or_default();
    let gains = setup.gains_for(period_s, &sim.weight_overrides()).map_err(|e| SimError(e.to_string()))?;
    let origin = setup.origin();
    let offset = |o: [f64; 3]| origin.position_m + Vector3::from(o);
    let wall_offsets: Vec<([f64; 3], [f64; 3])> = if cfg.tau.daemon.walls.is_empty() {
        scenario.iter().flat_map(|s| &s.wall).map(|w| (w.point_offset_m, w.normal)).collect()
    } else {
        cfg.tau.daemon.walls.iter().map(|w| (w.point_offset_m, w.normal)).collect()
    };
    let walls = wall_offsets
        .into_iter()
        .map(|(p, n)| Wall::new(offset(p), n.into()))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| SimError(format!("{}: wall: {e}", cfg.tau.source.display())))?;
    Ok(Control { setup, gains, walls, origin, sim })
}
