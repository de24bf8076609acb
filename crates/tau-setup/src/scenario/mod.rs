//! The scenario file (`config/scenarios/*.toml`): what is simulated (walls or a servo step, the hand, the
//! controller), how (period, substeps, encoder resolution, velocity filter, which imperfections are on), how the
//! run is analysed (the event time, the steady window) and the metrics it is expected to meet.
//!
//! Read like the main configuration: the text is parsed into the raw schema (`raw.rs`, unknown keys rejected),
//! then lowered (`lower.rs`) into the validated types here, defaults filled in. Every rejection is a
//! [`ScenarioError`] shown as `tau_config::ConfigError`s are, ``file:line:column: `key`: message``, the message
//! saying what is wrong and what is allowed. Positions are offsets from the operating point (the workspace
//! centre, thesis Table 3), in metres, world frame (z up, gravity along −z).
//!
//! The simulated device of the daemon (`[device] kind = "sim"`), the simulated drives (`tau-simdev`) and the
//! co-simulator (`tau cosim`) all load scenarios here.
//!
//! Not here: running the scenario (`tau-cosim`), computing the metrics (`tau_cosim::metrics`).

mod lower;
mod raw;

use std::collections::BTreeMap;
use std::path::Path;

use tau_config::{Config, ConfigError, SourceMap};
use tau_haptics::ContactConfig;
use tau_sim::{ForceProfile, Hand};

/// Default encoder resolution (counts per joint revolution): a 2048-line quadrature encoder (×4 = 8192 counts)
/// on the motor and the 10:1 capstan reduction.
pub const COUNTS_PER_REV_DEFAULT: f64 = 81_920.0;
/// Default integration steps per control period: 1, made finer where the period or the hand asks for it
/// ([`tau_sim::substeps_for`]).
pub const SUBSTEPS_DEFAULT: u32 = 1;
/// Default bandwidth of the α–β velocity estimator (Hz); see docs/rendering.md for the tuning.
pub const VELOCITY_FILTER_HZ_DEFAULT: f64 = 800.0;
/// Most integration steps per control period (`[simulation] substeps`).
pub const SUBSTEPS_MAX: u32 = 1000;
/// Longest simulated time of a scenario (s).
pub const DURATION_S_MAX: f64 = 60.0;
/// Default length of the final window over which steady values are averaged (s).
pub const STEADY_S_DEFAULT: f64 = 0.1;
/// Largest start tilt (`start_rpy_rad`, each angle, rad).
pub const START_TILT_RAD_MAX: f64 = 0.5;
/// Default settling band (m).
pub const SETTLE_BAND_M_DEFAULT: f64 = 2e-6;

/// Every metric the co-simulator may produce (`tau_cosim::metrics::evaluate`, the keys of `metrics.json`): an
/// `[expect]` or `[acceptance]` key must be one of them.
pub const METRIC_KEYS: &[&str] = &[
    "simulated_s",
    "wall_clock_s",
    "speed_x_real_time",
    "diverged",
    "fault_cycles",
    "stiffness_static_n_per_m",
    "stiffness_dynamic_n_per_m",
    "penetration_peak_m",
    "penetration_steady_m",
    "penetration_approach_peak_m",
    "penetration_ripple_m",
    "penetration_reversals",
    "ripple_frequency_hz",
    "force_ripple_n",
    "torque_ripple_nm",
    "tool_count_m",
    "stiffness_static_lower_bound",
    "contact_entries",
    "device_force_tangential_max_n",
    "device_force_tangential_steady_n",
    "device_work_push_j",
    "device_work_steady_j",
    "device_force_capacity_n",
    "effective_mass_kg",
    "stiffness_dynamic_bound_n_per_m",
    "period_for_dynamic_1e5_s",
    "friction_ratio_sliding",
    "force_steady_n",
    "oscillation",
    "settling_time_s",
    "contact_fraction",
    "slide_distance_m",
    "release_delay_s",
    "contact_after_release",
    "penetration_after_release_max_m",
    "torque_beyond_gravity_after_release_max_nm",
    "torque_beyond_gravity_max_nm",
    "hand_force_max_n",
    "hand_force_rms_n",
    "tcp_tracking_error_max_m",
    "overshoot_pct",
    "rise_time_s",
    "joint_deviation_max_rad",
    "tcp_deviation_max_m",
    "orientation_deviation_max_rad",
];

/// Which controller runs (`controller`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Controller {
    /// The position-control rendering of `tau-cycle` (contact point → IK → LQR-I).
    #[default]
    Position,
    /// The classic spring–damper force rendering, τ = Jᵀ(k·p·n − b·v_n) + gravity (thesis §2.1.1).
    SpringDamper,
}

/// Where the law's joint state comes from (`[simulation] estimator`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Estimator {
    /// The Kalman observer of the gain file (encoders and commanded torques).
    #[default]
    Observer,
    /// Measured angles and the α–β velocity estimate (`velocity_filter_hz`).
    AlphaBeta,
}

/// How the plant is simulated (`[simulation]`); every key optional, [`Simulation::default`] the defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct Simulation {
    /// Control period (s); the gain file's when absent (then the committed gains are used).
    pub period_s: Option<f64>,
    /// Integration steps per control period (1 ..= [`SUBSTEPS_MAX`]): at least this many, more where
    /// [`tau_sim::substeps_for`] asks for a finer step.
    pub substeps: u32,
    /// Encoder counts per joint revolution (all joints).
    pub counts_per_rev: f64,
    /// Bandwidth of the α–β velocity estimator (Hz): the spring–damper controller's, and the position
    /// controller's with `estimator = "alpha-beta"`.
    pub velocity_filter_hz: f64,
    /// The position controller's state estimate.
    pub estimator: Estimator,
    /// Observer process noise (rad/s²), overriding the configuration's (redesign).
    pub observer_process_noise_rad_per_s2: Option<f64>,
    /// LQR weight on the torque's change per period, overriding the configuration's (redesign).
    pub r_torque_rate: Option<f64>,
    /// Encoders report whole counts.
    pub quantization: bool,
    /// One control period of transport delay.
    pub transport_delay: bool,
    /// The drives saturate at the configuration's torque limits.
    pub torque_saturation: bool,
    /// LQR weight on the joint angles, overriding the configuration's (the gains are then redesigned).
    pub q_angle: Option<f64>,
    /// LQR weight on the joint velocities, overriding the configuration's (redesign).
    pub q_velocity: Option<f64>,
    /// LQR weight on the integral states, overriding the configuration's (redesign).
    pub q_integral: Option<f64>,
}

impl Simulation {
    /// The position controller's state estimate, as `tau-cycle` builds it.
    pub fn estimator_kind(&self) -> tau_cycle::EstimatorKind {
        match self.estimator {
            Estimator::Observer => tau_cycle::EstimatorKind::Observer,
            Estimator::AlphaBeta => tau_cycle::EstimatorKind::AlphaBeta { bandwidth_hz: self.velocity_filter_hz },
        }
    }

    /// The LQR and observer overrides of this simulation.
    pub fn weight_overrides(&self) -> crate::WeightOverrides {
        crate::WeightOverrides {
            q_angle: self.q_angle,
            q_velocity: self.q_velocity,
            q_integral: self.q_integral,
            observer_process_noise_rad_per_s2: self.observer_process_noise_rad_per_s2,
            r_torque_rate: self.r_torque_rate,
        }
    }
}

impl Default for Simulation {
    fn default() -> Self {
        Simulation {
            period_s: None,
            substeps: SUBSTEPS_DEFAULT,
            counts_per_rev: COUNTS_PER_REV_DEFAULT,
            velocity_filter_hz: VELOCITY_FILTER_HZ_DEFAULT,
            estimator: Estimator::Observer,
            observer_process_noise_rad_per_s2: None,
            r_torque_rate: None,
            quantization: true,
            transport_delay: true,
            torque_saturation: true,
            q_angle: None,
            q_velocity: None,
            q_integral: None,
        }
    }
}

/// A virtual wall (`[[wall]]`).
#[derive(Clone, Debug, PartialEq)]
pub struct WallSpec {
    /// A point on the surface, offset from the operating point (m).
    pub point_offset_m: [f64; 3],
    /// Outward normal (into free space; any length).
    pub normal: [f64; 3],
    /// Surface friction (`friction_static`, `friction_kinetic`); `None`: frictionless (the default).
    pub friction: Option<tau_haptics::Friction>,
}

impl WallSpec {
    /// The wall in the world frame, the operating point at `origin_m`.
    ///
    /// # Errors
    /// As `tau_haptics::Wall::new` (not for a validated spec).
    pub fn to_world(&self, origin_m: &nalgebra::Vector3<f64>) -> Result<tau_haptics::Wall, tau_haptics::WallError> {
        let point = origin_m + nalgebra::Vector3::from(self.point_offset_m);
        Ok(tau_haptics::Wall::new(point, self.normal.into())?.with_friction(self.friction))
    }
}

/// The thesis's Table 2 case (`[servo]`): no walls, the controller holds a joint reference that steps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ServoSpec {
    /// The TCP step (m), from the operating point to the new reference.
    pub step_m: [f64; 3],
    /// When the reference steps (s).
    pub at_s: f64,
    /// The reference prefilter's natural frequency (Hz; `tau_law::Prefilter`, critically damped): the step is
    /// shaped before the law sees it (two-degree-of-freedom: the loop's disturbance answer is unchanged).
    /// `None`: the raw step.
    pub prefilter_hz: Option<f64>,
}

/// The spring–damper wall (`[spring_damper]`), for `controller = "spring-damper"`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpringDamperSpec {
    /// Wall stiffness k (N/m).
    pub stiffness_n_per_m: f64,
    /// Wall damping b (N·s/m), acting on the normal velocity while penetrating.
    pub damping_n_s_per_m: f64,
}

/// How the run is analysed (`[analysis]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Analysis {
    /// The event the metrics are measured from (s): the push, the disturbance, the pull, the slide start.
    pub event_s: f64,
    /// Length of the final window over which steady values are averaged (s); [`STEADY_S_DEFAULT`] when absent.
    pub steady_s: f64,
    /// Smallest penetration swing (m) that counts as a reversal for `oscillation`. `None` (the default): one
    /// encoder count at the tool along the wall's normal (the co-simulator computes it at the event's pose,
    /// about 8–11 µm for the TAU), so a ripple within the sensing resolution is not an oscillation and one of a
    /// count or more is.
    pub oscillation_tolerance_m: Option<f64>,
    /// Settling band (m): a signal has settled once it stays within this of its final value (or 2 % of the
    /// step, whichever is larger); [`SETTLE_BAND_M_DEFAULT`] when absent.
    pub settle_band_m: f64,
}

/// An expected metric (`[expect]`, `[acceptance]`): a bound or a boolean.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Expectation {
    /// The metric must equal this boolean.
    Flag(bool),
    /// The metric must lie within the bounds given (at least one).
    Range {
        /// Smallest allowed value.
        min: Option<f64>,
        /// Largest allowed value.
        max: Option<f64>,
    },
}

/// The hand (`[hand]`): [`tau_sim::Hand`] with target positions as offsets from the operating point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct HandSpec {
    /// Force profiles, summed (N, world frame).
    pub force: Vec<ForceProfile>,
    /// Spring–damper hand; waypoints `[t_s, dx_m, dy_m, dz_m]` are offsets from the operating point.
    pub spring: Option<tau_sim::SpringHand>,
}

impl HandSpec {
    /// The hand in world coordinates, for an operating point at `origin_m`.
    pub fn to_world(&self, origin_m: &[f64; 3]) -> Hand {
        let spring = self.spring.clone().map(|mut s| {
            for w in &mut s.target.waypoints {
                for k in 0..3 {
                    w[k + 1] += origin_m[k];
                }
            }
            s
        });
        Hand { force: self.force.clone(), spring }
    }
}

/// A scenario file, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Short name (the output's file names).
    pub name: String,
    /// What it shows.
    pub description: String,
    /// Simulated time (s).
    pub duration_s: f64,
    /// The controller.
    pub controller: Controller,
    /// Simulation settings.
    pub simulation: Simulation,
    /// Start pose: TCP offset from the operating point (m); at rest.
    pub start_offset_m: [f64; 3],
    /// Start pose: the tool's roll, pitch and yaw relative to the operating orientation (rad, each within
    /// ±[`START_TILT_RAD_MAX`]; default level).
    pub start_rpy_rad: [f64; 3],
    /// Virtual walls.
    pub wall: Vec<WallSpec>,
    /// Contact thresholds (`[contact]`; [`ContactConfig::default`] for the keys it leaves out).
    pub contact: ContactConfig,
    /// The Table 2 servo case (then `wall` must be empty).
    pub servo: Option<ServoSpec>,
    /// The spring–damper wall's parameters.
    pub spring_damper: Option<SpringDamperSpec>,
    /// The hand.
    pub hand: HandSpec,
    /// Analysis settings.
    pub analysis: Analysis,
    /// Expected metrics, by metrics.json key: what this code measures today, checked by a test (a regression
    /// guard).
    pub expect: BTreeMap<String, Expectation>,
    /// The acceptance rows, by metrics.json key: evaluated and reported (met or not, with the value) in
    /// `metrics.json` and by the test, never loosened to pass.
    pub acceptance: BTreeMap<String, Expectation>,
}

/// Why a scenario was rejected: the file, line, column and dotted key, and what is wrong and allowed, shown as
/// the configuration's errors are: ``file:line:column: `key`: message``.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error(transparent)]
pub struct ScenarioError(pub ConfigError);

impl Scenario {
    /// The TCP pose the scenario starts from, given the operating point: `start_offset_m` from its position and
    /// `start_rpy_rad` on its orientation (in the operating frame).
    pub fn start_tcp(&self, origin: &tau_kinematics::Pose) -> tau_kinematics::Pose {
        let [roll, pitch, yaw] = self.start_rpy_rad;
        // from_euler_angles(roll, pitch, yaw) is Rz(yaw)·Ry(pitch)·Rx(roll), the convention of `Pose::rpy_rad`.
        let tilt = nalgebra::UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        tau_kinematics::Pose::new(
            origin.position_m + nalgebra::Vector3::from(self.start_offset_m),
            origin.orientation * tilt,
        )
    }

    /// Reads and validates a scenario file.
    ///
    /// # Errors
    /// Unreadable file, TOML or schema errors, invalid values: each with the file, line, column and key.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        Scenario::parse(&Config::read(path).map_err(ScenarioError)?, path)
    }

    /// Parses and validates scenario text; `file` names it in errors.
    ///
    /// # Errors
    /// As [`Scenario::load`].
    pub fn parse(text: &str, file: &Path) -> Result<Scenario, ScenarioError> {
        let map = SourceMap::new(file, text);
        let raw: raw::RawScenario = toml::from_str(text).map_err(|e| ScenarioError(with_hint(map.parse_error(&e))))?;
        lower::lower(&map, raw).map_err(ScenarioError)
    }

    /// The control period (s) given the gain file's.
    pub fn period_s(&self, default_s: f64) -> f64 {
        self.simulation.period_s.unwrap_or(default_s)
    }
}

/// Adds what to do to the parser's terse messages.
fn with_hint(mut e: ConfigError) -> ConfigError {
    if e.message.starts_with("missing field") {
        e.message.push_str(": add it (the committed config/scenarios/*.toml are examples)");
    } else if e.message.starts_with("unknown field") {
        e.message.push_str("; check the spelling (unknown keys are rejected so that a typo cannot be ignored)");
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Five lines: top-level keys of a snippet go before them (from line 1), tables after (from line 6).
    const MINIMAL: &str = "name = \"x\"\ndescription = \"d\"\nduration_s = 1.0\n[analysis]\nevent_s = 0.5\n";

    /// The message for MINIMAL with `extra` (a whole file if it starts with `name`).
    fn rejection(extra: &str) -> String {
        // Top-level keys must come before the first table.
        let text = match extra {
            _ if extra.starts_with("name") => extra.to_string(),
            _ if extra.starts_with('[') => format!("{MINIMAL}{extra}"),
            _ => format!("{extra}{MINIMAL}"),
        };
        Scenario::parse(&text, Path::new("s.toml")).expect_err("must be rejected").to_string()
    }

    #[test]
    fn minimal_scenario_has_the_defaults() {
        let s = Scenario::parse(MINIMAL, Path::new("s.toml")).expect("valid");
        assert_eq!(s.simulation, Simulation::default());
        assert_eq!(s.simulation.counts_per_rev, COUNTS_PER_REV_DEFAULT);
        assert_eq!(s.simulation.substeps, SUBSTEPS_DEFAULT);
        assert!(s.simulation.quantization && s.simulation.transport_delay && s.simulation.torque_saturation);
        assert_eq!(s.controller, Controller::Position);
        assert_eq!(s.contact, ContactConfig::default());
        let a = s.analysis;
        assert_eq!(
            (a.steady_s, a.oscillation_tolerance_m, a.settle_band_m),
            (STEADY_S_DEFAULT, None, SETTLE_BAND_M_DEFAULT)
        );
    }

    #[test]
    fn every_rejection_names_the_file_line_column_and_key() {
        let cases: &[(&str, &str)] = &[
            (
                "bogus = 1\n",
                "s.toml:1:1: `bogus`: unknown field `bogus`, expected one of `name`, `description`, `duration_s`, `controller`, `simulation`, `start_offset_m`, `start_rpy_rad`, `wall`, `contact`, `servo`, `spring_damper`, `hand`, `analysis`, `expect`, `acceptance`; check the spelling (unknown keys are rejected so that a typo cannot be ignored)",
            ),
            ("[simulation]\nsubsteps = 0\n", "s.toml:7:1: `simulation.substeps`: must be 1 ..= 1000, got 0"),
            (
                "[simulation]\ncounts_per_rev = -1.0\n",
                "s.toml:7:1: `simulation.counts_per_rev`: must be positive and finite, got -1",
            ),
            ("[simulation]\nperiod_s = 0.0\n", "s.toml:7:1: `simulation.period_s`: must be positive and finite, got 0"),
            ("[simulation]\nq_angle = nan\n", "s.toml:7:1: `simulation.q_angle`: must be positive and finite, got NaN"),
            (
                "[simulation]\nr_torque_rate = -1.0\n",
                "s.toml:7:1: `simulation.r_torque_rate`: must be finite and ≥ 0, got -1",
            ),
            (
                "[simulation]\nestimator = \"kalman\"\n",
                "s.toml:7:13: `simulation.estimator`: unknown variant `kalman`, expected `observer` or `alpha-beta`",
            ),
            (
                "[simulation]\nsubsteps = -3\n",
                "s.toml:7:12: `simulation.substeps`: invalid value: integer `-3`, expected u32",
            ),
            (
                "[simulation]\nbogus = 1\n",
                "s.toml:7:1: `simulation.bogus`: unknown field `bogus`, expected one of `period_s`, `substeps`, `counts_per_rev`, `velocity_filter_hz`, `estimator`, `observer_process_noise_rad_per_s2`, `r_torque_rate`, `quantization`, `transport_delay`, `torque_saturation`, `q_angle`, `q_velocity`, `q_integral`; check the spelling (unknown keys are rejected so that a typo cannot be ignored)",
            ),
            (
                "name = \"x\"\ndescription = \"d\"\nduration_s = 1.0\n[analysis]\nevent_s = 1.0\n",
                "s.toml:5:1: `analysis.event_s`: must lie in [0, duration_s = 1) s, got 1",
            ),
            (
                "name = \"x\"\ndescription = \"d\"\nduration_s = 1.0\n[analysis]\nevent_s = 0.5\nsteady_s = 0.0\n",
                "s.toml:6:1: `analysis.steady_s`: must be positive and finite, got 0",
            ),
            (
                "name = \"x\"\ndescription = \"d\"\nduration_s = 1.0\n",
                "s.toml:1:1: missing field `analysis`: add it (the committed config/scenarios/*.toml are examples)",
            ),
            (
                "[expect]\nnot_a_metric = { max = 1.0 }\n",
                "s.toml:7:1: `expect.not_a_metric`: not a metric; known: simulated_s, wall_clock_s, speed_x_real_time, diverged, fault_cycles, stiffness_static_n_per_m, stiffness_dynamic_n_per_m, penetration_peak_m, penetration_steady_m, penetration_approach_peak_m, penetration_ripple_m, penetration_reversals, ripple_frequency_hz, force_ripple_n, torque_ripple_nm, tool_count_m, stiffness_static_lower_bound, contact_entries, device_force_tangential_max_n, device_force_tangential_steady_n, device_work_push_j, device_work_steady_j, device_force_capacity_n, effective_mass_kg, stiffness_dynamic_bound_n_per_m, period_for_dynamic_1e5_s, friction_ratio_sliding, force_steady_n, oscillation, settling_time_s, contact_fraction, slide_distance_m, release_delay_s, contact_after_release, penetration_after_release_max_m, torque_beyond_gravity_after_release_max_nm, torque_beyond_gravity_max_nm, hand_force_max_n, hand_force_rms_n, tcp_tracking_error_max_m, overshoot_pct, rise_time_s, joint_deviation_max_rad, tcp_deviation_max_m, orientation_deviation_max_rad",
            ),
            (
                "[expect]\ndiverged = \"no\"\n",
                "s.toml:7:12: `expect.diverged`: invalid type: string \"no\", expected `true`, `false` or a range `{ min = …, max = … }` (either bound or both)",
            ),
            (
                "[expect]\npenetration_peak_m = { maxx = 1.0 }\n",
                "s.toml:7:24: `expect.penetration_peak_m.maxx`: unknown field `maxx`, expected `min` or `max`; check the spelling (unknown keys are rejected so that a typo cannot be ignored)",
            ),
            (
                "[expect]\npenetration_peak_m = {}\n",
                "s.toml:7:1: `expect.penetration_peak_m`: give `min`, `max` or both",
            ),
            (
                "[acceptance]\npenetration_peak_m = { min = 2.0, max = 1e-3 }\n",
                "s.toml:7:35: `acceptance.penetration_peak_m.max`: must not be below min = 2, got 0.001",
            ),
            (
                "controller = \"spring-damper\"\n",
                "s.toml:1:1: `controller`: \"spring-damper\" needs a `[spring_damper]` table (stiffness_n_per_m, damping_n_s_per_m)",
            ),
            (
                "controller = \"impedance\"\n",
                "s.toml:1:14: `controller`: unknown variant `impedance`, expected `position` or `spring-damper`",
            ),
            (
                "[spring_damper]\nstiffness_n_per_m = 0.0\ndamping_n_s_per_m = 1.0\n",
                "s.toml:7:1: `spring_damper.stiffness_n_per_m`: must be positive and finite, got 0",
            ),
            (
                "[[wall]]\npoint_offset_m = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 0.0]\n",
                "s.toml:8:1: `wall[1].normal`: must not be zero (the outward normal, pointing into free space; any length, it is normalised)",
            ),
            (
                "[[wall]]\npoint_offset_m = [0.0, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n[[wall]]\npoint_offset_m = [0.0, inf, 0.0]\nnormal = [1.0, 0.0, 0.0]\n",
                "s.toml:10:1: `wall[2].point_offset_m`: all three components must be finite numbers, got [0, inf, 0]",
            ),
            (
                "[[wall]]\npoint_offset_m = [0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n",
                "s.toml:7:18: `wall[1].point_offset_m`: expected 3 numbers, got 2",
            ),
            (
                "[[wall]]\npoint_offset_m = [0.0, 0.0, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n",
                "s.toml:7:18: `wall[1].point_offset_m`: expected 3 numbers, got 4",
            ),
            (
                "start_offset_m = [0.0, 0.0, 0.0, \"junk\"]\n",
                "s.toml:1:18: `start_offset_m`: expected 3 numbers, got 4",
            ),
            (
                "[servo]\nstep_m = [0.0005, 0.0, 0.0]\nat_s = 0.1\n[[wall]]\npoint_offset_m = [0.0, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\n",
                "s.toml:6:2: `servo`: the servo case has no walls; remove the `[[wall]]` tables or `[servo]`",
            ),
            (
                "[servo]\nstep_m = [0.0005, 0.0, 0.0]\nat_s = 2.0\n",
                "s.toml:8:1: `servo.at_s`: must lie in [0, duration_s = 1) s, got 2",
            ),
            (
                "[contact]\nenter_threshold_m = 0.0\n",
                "s.toml:7:1: `contact.enter_threshold_m`: must be a positive, finite depth in metres, got 0",
            ),
            ("[contact]\nrelease_cycles = 0\n", "s.toml:7:1: `contact.release_cycles`: must be at least 1"),
            (
                "[[wall]]\npoint_offset_m = [-0.01, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\nfriction_static = 0.4\n",
                "s.toml:6:1: `wall[1].friction_kinetic`: missing: a wall's friction takes both friction_static and friction_kinetic (coefficients in [0, 2], kinetic ≤ static)",
            ),
            (
                "[[wall]]\npoint_offset_m = [-0.01, 0.0, 0.0]\nnormal = [1.0, 0.0, 0.0]\nfriction_static = 0.2\nfriction_kinetic = 0.3\n",
                "s.toml:9:1: `wall[1].friction_static`: the kinetic friction coefficient (0.3) must not exceed the static one (0.2)",
            ),
            (
                "[servo]\nstep_m = [0.0005, 0.0, 0.0]\nat_s = 0.1\nprefilter_hz = -5.0\n",
                "s.toml:9:1: `servo.prefilter_hz`: must be positive and finite, got -5",
            ),
            (
                "[contact]\nrelease_depth_m = 2e-4\n",
                "s.toml:7:1: `contact.release_depth_m`: must be a depth in metres from 0 to enter_threshold_m (0.00003), got 0.0002",
            ),
            (
                "[hand]\nforce = [{ kind = \"step\", force_n = [1.0, 0.0, 0.0] }]\n",
                "s.toml:7:9: `hand.force`: missing field `at_s`: add it (the committed config/scenarios/*.toml are examples)",
            ),
            (
                "[[hand.force]]\nkind = \"step\"\nforce_n = [1.0, 0.0, 0.0]\n",
                "s.toml:6:1: `hand.force`: missing field `at_s`: add it (the committed config/scenarios/*.toml are examples)",
            ),
            (
                "[[hand.force]]\nkind = \"shove\"\nforce_n = [1.0, 0.0, 0.0]\n",
                "s.toml:7:8: `hand.force[1].kind`: unknown variant `shove`, expected one of `step`, `ramp`, `sinusoid`, `window`",
            ),
            (
                "[[hand.force]]\nkind = \"step\"\nforce_n = [1.0, 0.0, 0.0]\nat_s = 0.1\n[[hand.force]]\nkind = \"window\"\nforce_n = [1.0, 0.0, 0.0]\nfrom_s = 0.5\nuntil_s = 0.4\n",
                "s.toml:14:1: `hand.force[2].until_s`: must not be before from_s = 0.5 s, got 0.4",
            ),
            (
                "[hand.spring]\nstiffness_n_per_m = 100.0\ndamping_n_s_per_m = 1.0\n[hand.spring.target]\nwaypoints = []\n",
                "s.toml:10:1: `hand.spring.target.waypoints`: give at least one waypoint [t_s, dx_m, dy_m, dz_m]",
            ),
            (
                "[hand.spring]\nstiffness_n_per_m = 100.0\ndamping_n_s_per_m = 1.0\n[hand.spring.target]\nwaypoints = [[0.5, 0.0, 0.0, 0.0], [0.2, 0.0, 0.0, 0.0]]\n",
                "s.toml:10:36: `hand.spring.target.waypoints[2]`: its time 0.2 s is before the previous waypoint's 0.5 s: list the waypoints in time order",
            ),
            (
                "[hand.spring]\nstiffness_n_per_m = -100.0\ndamping_n_s_per_m = 1.0\n[hand.spring.target]\nwaypoints = [[0.0, 0.0, 0.0, 0.0]]\n",
                "s.toml:7:1: `hand.spring.stiffness_n_per_m`: must be finite and ≥ 0, got -100",
            ),
            (
                "start_offset_m = [0.0, 0.0, nan]\n",
                "s.toml:1:1: `start_offset_m`: all three components must be finite numbers, got [0, 0, NaN]",
            ),
            (
                "start_rpy_rad = [0.0, 0.7, 0.0]\n",
                "s.toml:1:1: `start_rpy_rad`: pitch = 0.7 rad: each angle must lie within ±0.5 rad of the operating orientation (the TAU's parallel chains do not reach much further)",
            ),
            (
                "name = \"x\"\ndescription = \"d\"\nduration_s = 61.0\n[analysis]\nevent_s = 0.5\n",
                "s.toml:3:1: `duration_s`: at most 60 s of simulated time, got 61",
            ),
            (
                "name = \"x\"\ndescription = \"d\"\nduration_s = -1.0\n[analysis]\nevent_s = 0.5\n",
                "s.toml:3:1: `duration_s`: must be positive and finite, got -1",
            ),
            (
                "name = \"x\"\ndescription = \"d\"\nduration_s = 1.0\n[analysis\nevent_s = 0.5\n",
                "s.toml:4:10: unclosed table, expected `]`",
            ),
        ];
        let mut wrong = Vec::new();
        for (extra, expected) in cases {
            let got = rejection(extra);
            if got != *expected {
                wrong.push(format!("{extra:?}\n  expected: {expected}\n  got:      {got}"));
            }
        }
        assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    }

    #[test]
    fn an_unreadable_file_is_named() {
        let e = Scenario::load(Path::new("no/such/scenario.toml")).expect_err("no file");
        assert!(e.to_string().starts_with("no/such/scenario.toml: cannot read the file: "), "{e}");
    }

    #[test]
    fn hand_targets_are_offsets_from_the_operating_point() {
        let text = format!(
            "{MINIMAL}[hand.spring]\nstiffness_n_per_m = 100.0\ndamping_n_s_per_m = 1.0\n\
             [hand.spring.target]\nwaypoints = [[0.0, 0.001, 0.0, 0.0]]\n"
        );
        let s = Scenario::parse(&text, Path::new("s.toml")).expect("valid");
        let hand = s.hand.to_world(&[1.0, 2.0, 3.0]);
        let w = hand.spring.expect("spring").target.waypoints[0];
        assert_eq!(w, [0.0, 1.001, 2.0, 3.0]);
    }

    #[test]
    fn numbers_print_readably() {
        let shown: Vec<String> = [0.0, -1.0, 0.5, 81_920.0, 1e-9, 3e7, f64::NAN].map(tau_config::num).into();
        assert_eq!(shown, ["0", "-1", "0.5", "81920", "1e-9", "3e7", "NaN"]);
    }
}
