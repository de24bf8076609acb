//! [`build`]: a validated [`DaemonConfig`] turned into the [`Rig`] the daemon runs — the model and the
//! hash-checked gains ([`Setup`], redesigned for the loop period and the scenario's weights exactly as `tau cosim`
//! does), the walls (`[[wall]]`, else the scenario's), the control cycle ([`HapticCycle`]) and the device chosen
//! by `[device] kind`: the in-process simulated TAU built here (`"sim"`: the optional scenario of `[device.sim]
//! scenario` with its hand, start pose, contact thresholds and velocity filter, `[device.sim]`'s own keys over the
//! scenario's `[simulation]`), or the CAN plan of the drives (`"can"`: the cycle starts at the operating point,
//! arming resets it bumplessly at the measured pose; the daemon opens the socket). `taud`, `taud --check` and
//! `tau replay` all build through here, so `--check` builds exactly what the run builds but the socket.
//!
//! Not here: the cycle function (`cycle.rs`), the plant (`tau-sim`), opening a CAN interface (`tau-can`, in the
//! daemon), the co-simulation loop (`tau-cosim`).

use nalgebra::Vector3;
use tau_config::DeviceSettings;
use tau_cycle::{Cycle, Tuning};
use tau_dynamics::State;
use tau_haptics::Wall;
use tau_kinematics::Pose;
use tau_protocol::CanSettings;
use tau_sim::{Hand, Plant, PlantSettings, Realism, SimDevice};

use crate::config::DaemonConfig;
use crate::cycle::{CommandRamp, HapticCycle};
use crate::scenario::{Scenario, Simulation};
use crate::{Setup, SetupError};

/// What the daemon runs: the cycle, its walls and the device.
pub struct Rig {
    /// The control cycle.
    pub cycle: HapticCycle,
    /// The walls rendered (world frame).
    pub walls: Vec<Wall>,
    /// The device `[device] kind` chose.
    pub device: DevicePlan,
}

/// The device of a [`Rig`] (built once at start-up: the size difference of the variants does not matter).
#[allow(clippy::large_enum_variant)]
pub enum DevicePlan {
    /// The in-process simulated TAU (`[device] kind = "sim"`), built.
    Sim(SimPlan),
    /// The drives on a CAN bus (`[device] kind = "can"`): the settings to open the interface with.
    Can(CanSettings),
}

/// The simulated device and the scenario it was built from.
pub struct SimPlan {
    /// The simulated TAU behind the `Device` boundary.
    pub device: SimDevice,
    /// The scenario, if any.
    pub scenario: Option<Scenario>,
}

impl SimPlan {
    /// The true penetration of the simulated TCP into the deepest wall (m, positive inside); `None` without walls.
    pub fn true_penetration_m(device: &SimDevice, walls: &[Wall]) -> Option<f64> {
        let tcp = device.plant().tcp().position_m;
        walls.iter().map(|w| w.penetration_m(&tcp)).reduce(f64::max)
    }
}

/// Builds the rig from a validated configuration (everything before the first cycle except opening a CAN socket).
///
/// Control periods of `safety.soft_start_s` (rounded up).
fn soft_start_periods(cfg: &DaemonConfig) -> u32 {
    let periods = (cfg.tau.daemon.safety.soft_start_s / (cfg.period_ns as f64 * 1e-9) - 1e-9).ceil();
    periods.clamp(0.0, f64::from(u32::MAX)) as u32
}

/// # Errors
/// [`SetupError`]: the gain file, the model, a redesign, the scenario, a wall, the simulated start pose, the cycle.
pub fn build(cfg: &DaemonConfig) -> Result<Rig, SetupError> {
    match &cfg.tau.daemon.device {
        DeviceSettings::Sim(dev) => {
            let scenario = dev.scenario.as_deref().map(Scenario::load).transpose()?;
            if let (Some(path), Some(s)) = (dev.scenario.as_deref(), scenario.as_ref()) {
                start_checked(cfg, s, path)?;
            }
            let Control { setup, gains, walls, origin, sim } = control(cfg, scenario.as_ref())?;
            let period_s = cfg.period_ns as f64 * 1e-9;
            let start_tcp = scenario.as_ref().map_or(origin, |s| s.start_tcp(&origin));
            let hand = scenario.as_ref().map_or_else(Hand::default, |s| s.hand.to_world(&origin.position_m.into()));
            // The integration step as the co-simulator chooses it.
            let substeps = tau_sim::substeps_for(period_s, dev.substeps.unwrap_or(sim.substeps), &hand);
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
            let q0 = plant.encoders().map_err(SetupError::StartPose)?;
            let contact = scenario.as_ref().map(|s| s.contact).unwrap_or_default();
            let cycle = Cycle::build(model, &walls, contact, &gains, sim.estimator_kind(), &q0, &start_tcp)
                .map_err(SetupError::Cycle)?;
            Ok(Rig {
                cycle: HapticCycle::new(cycle, start_tcp).with_ramp(ramp(cfg)),
                walls,
                // The simulated user holds the tool until the soft start has brought the motors up to its weight.
                device: DevicePlan::Sim(SimPlan {
                    device: SimDevice::new(plant).release_after(soft_start_periods(cfg)),
                    scenario,
                }),
            })
        }
        DeviceSettings::Can(settings) => {
            let Control { setup, gains, walls, origin, sim } = control(cfg, None)?;
            // The drives' pose is unknown until they answer: the cycle starts at the operating point.
            let q0 = cfg.tau.kinematics.home_joints();
            let cycle =
                Cycle::build(setup.model, &walls, Default::default(), &gains, sim.estimator_kind(), &q0, &origin)
                    .map_err(SetupError::Cycle)?;
            Ok(Rig {
                cycle: HapticCycle::new(cycle, origin).with_ramp(ramp(cfg)),
                walls,
                device: DevicePlan::Can(settings.as_ref().clone()),
            })
        }
    }
}

/// The simulated device's start (the operating point plus the scenario's `start_offset_m`) inside the workspace
/// box and outside every `[[wall]]` (the operating point itself and a scenario's own walls are checked where they
/// are read: `tau-config`, the scenario's lowering); an error names the scenario's `start_offset_m`.
fn start_checked(cfg: &DaemonConfig, scenario: &Scenario, path: &std::path::Path) -> Result<(), SetupError> {
    let offset_m = scenario.start_offset_m;
    if offset_m == [0.0; 3] {
        return Ok(());
    }
    let geometry = cfg.tau.kinematics.geometry();
    let (home, box_) = (geometry.home.position_m, &geometry.workspace);
    let start = [home.x + offset_m[0], home.y + offset_m[1], home.z + offset_m[2]];
    let outside = (0..3).find(|&k| (start[k] - box_.center_m[k]).abs() > box_.half_extent_m[k]).map(|k| {
        format!(
            "the start is outside the [workspace] box of {}: {} = {} mm, the box spans {} ..= {} mm; the box's \
             faces would push the tool in with saturated torque. Move the start into the box",
            cfg.tau.source.display(),
            ["x", "y", "z"][k],
            tau_config::num_mm(start[k]),
            tau_config::num_mm(box_.center_m[k] - box_.half_extent_m[k]),
            tau_config::num_mm(box_.center_m[k] + box_.half_extent_m[k])
        )
    });
    let inside = cfg.tau.daemon.walls.iter().enumerate().find_map(|(i, w)| {
        let depth_m = tau_config::depth_inside_wall_m(offset_m, w.point_offset_m, w.normal);
        (depth_m > 0.0).then(|| {
            format!(
                "the start is {} mm inside wall[{}] of {}: {}",
                tau_config::num_mm(depth_m),
                i + 1,
                cfg.tau.source.display(),
                tau_config::START_INSIDE_WALL_FIX
            )
        })
    });
    match outside.or(inside) {
        None => Ok(()),
        Some(message) => {
            let text = tau_config::Config::read(path)?;
            let e = tau_config::Config::error_at(&text, path, "start_offset_m", message);
            Err(SetupError::Scenario(crate::ScenarioError(e)))
        }
    }
}

/// How fast commands may change the torque: the soft start's rate (`[limits]`, `[safety] soft_start_s`, the
/// period).
fn ramp(cfg: &DaemonConfig) -> CommandRamp {
    CommandRamp::new(&cfg.tau.torque_nm_max, cfg.tau.daemon.safety.soft_start_s, cfg.period_ns as f64 * 1e-9)
}

/// What every device's control cycle is built from.
struct Control {
    /// The model and the hash-checked gain file.
    setup: Setup,
    /// The gains for this period and these weights.
    gains: Tuning,
    /// The walls rendered (world frame).
    walls: Vec<Wall>,
    /// The operating point.
    origin: Pose,
    /// The scenario's `[simulation]` (defaults without one): estimator, weight overrides, plant realism.
    sim: Simulation,
}

/// The model and gains (redesigned for the loop period and the scenario's weights), the walls (`[[wall]]`, else
/// the scenario's), the operating point.
fn control(cfg: &DaemonConfig, scenario: Option<&Scenario>) -> Result<Control, SetupError> {
    let setup = Setup::new(cfg.tau.clone())?;
    let period_s = cfg.period_ns as f64 * 1e-9;
    let sim = scenario.map(|s| s.simulation.clone()).unwrap_or_default();
    let gains = setup.gains_for(period_s, &sim.weight_overrides())?;
    let origin = setup.origin();
    let offset = |o: [f64; 3]| origin.position_m + Vector3::from(o);
    // The configuration's walls are frictionless; a scenario's carry their `friction_*` keys.
    let wall_specs: Vec<([f64; 3], [f64; 3], Option<tau_haptics::Friction>)> = if cfg.tau.daemon.walls.is_empty() {
        scenario.iter().flat_map(|s| &s.wall).map(|w| (w.point_offset_m, w.normal, w.friction)).collect()
    } else {
        cfg.tau.daemon.walls.iter().map(|w| (w.point_offset_m, w.normal, None)).collect()
    };
    let walls = wall_specs
        .into_iter()
        .map(|(p, n, f)| Wall::new(offset(p), n.into()).map(|w| w.with_friction(f)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| SetupError::Wall { file: cfg.tau.source.clone(), source })?;
    Ok(Control { setup, gains, walls, origin, sim })
}
