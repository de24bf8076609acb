//! The scenario file (`config/scenarios/*.toml`): what is simulated (walls or a servo step, the hand, the
//! controller), how (period, substeps, encoder resolution, velocity filter, which imperfections are on), how the
//! run is analysed (the event time, the steady window) and the metrics it is expected to meet.
//!
//! Raw TOML is parsed with unknown keys rejected; `toml` errors carry the line, column and key, and every
//! error names the file. Positions are offsets from the operating point (the workspace centre, thesis Table 3),
//! in metres, world frame (z up, gravity along −z).
//!
//! The simulated device of the daemon (`[device] kind = "sim"`), the simulated drives (`tau-simdev`) and the
//! co-simulator (`tau cosim`) all load scenarios here.
//!
//! Not here: running the scenario (`tau-cosim`), computing the metrics (`tau_cosim::metrics`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use tau_haptics::ContactConfig;
use tau_sim::{ForceProfile, Hand};

/// Default encoder resolution (counts per joint revolution): a 2048-line quadrature encoder (×4 = 8192 counts)
/// on the motor and the 10:1 capstan reduction.
pub const COUNTS_PER_REV_DEFAULT: f64 = 81_920.0;
/// Default integration steps per 1 ms control period (10 kHz).
pub const SUBSTEPS_DEFAULT: u32 = 10;
/// Default bandwidth of the α–β velocity estimator (Hz); see docs/rendering.md for the tuning.
pub const VELOCITY_FILTER_HZ_DEFAULT: f64 = 800.0;
/// Finest integration step the co-simulator accepts (s): 10 kHz or faster.
pub const STEP_S_MAX: f64 = 1e-4;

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

/// Which controller runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Controller {
    /// The position-control rendering of `tau-cycle` (contact point → IK → LQR-I).
    #[default]
    Position,
    /// The classic spring–damper force rendering, τ = Jᵀ(k·p·n − b·v_n) + gravity (thesis §2.1.1).
    SpringDamper,
}

/// Where the law's joint state comes from (`[simulation] estimator`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Estimator {
    /// The Kalman observer of the gain file (encoders and commanded torques).
    #[default]
    Observer,
    /// Measured angles and the α–β velocity estimate (`velocity_filter_hz`).
    AlphaBeta,
}

/// How the plant is simulated (`[simulation]`); every key optional.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Simulation {
    /// Control period (s); the gain file's when absent (then the committed gains are used).
    pub period_s: Option<f64>,
    /// Integration steps per control period; the step must be ≤ [`STEP_S_MAX`].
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
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// A point on the surface, offset from the operating point (m).
    pub point_offset_m: [f64; 3],
    /// Outward normal (into free space; any length).
    pub normal: [f64; 3],
}

/// Contact thresholds (`[contact]`), overriding [`ContactConfig::default`].
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContactSpec {
    /// See [`ContactConfig::enter_threshold_m`].
    pub enter_threshold_m: Option<f64>,
    /// See [`ContactConfig::release_threshold_n`].
    pub release_threshold_n: Option<f64>,
    /// See [`ContactConfig::release_cycles`].
    pub release_cycles: Option<u32>,
    /// See [`ContactConfig::escape_distance_m`].
    pub escape_distance_m: Option<f64>,
}

impl ContactSpec {
    /// The thresholds, defaults filled in.
    pub fn config(&self) -> ContactConfig {
        let d = ContactConfig::default();
        ContactConfig {
            enter_threshold_m: self.enter_threshold_m.unwrap_or(d.enter_threshold_m),
            release_threshold_n: self.release_threshold_n.unwrap_or(d.release_threshold_n),
            release_cycles: self.release_cycles.unwrap_or(d.release_cycles),
            escape_distance_m: self.escape_distance_m.unwrap_or(d.escape_distance_m),
        }
    }
}

/// The thesis's Table 2 case (`[servo]`): no walls, the controller holds a joint reference that steps.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoSpec {
    /// The TCP step (m), from the operating point to the new reference.
    pub step_m: [f64; 3],
    /// When the reference steps (s).
    pub at_s: f64,
}

/// The spring–damper wall (`[spring_damper]`), for `controller = "spring-damper"`.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpringDamperSpec {
    /// Wall stiffness k (N/m).
    pub stiffness_n_per_m: f64,
    /// Wall damping b (N·s/m), acting on the normal velocity while penetrating.
    pub damping_n_s_per_m: f64,
}

/// How the run is analysed (`[analysis]`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Analysis {
    /// The event the metrics are measured from (s): the push, the disturbance, the pull, the slide start.
    pub event_s: f64,
    /// Length of the final window over which steady values are averaged (s).
    #[serde(default = "default_steady_s")]
    pub steady_s: f64,
    /// Smallest penetration swing (m) that counts as a reversal for `oscillation` (below: encoder-level jitter).
    #[serde(default = "default_oscillation_tolerance_m")]
    pub oscillation_tolerance_m: f64,
    /// Settling band (m): a signal has settled once it stays within this of its final value (or 2 % of the
    /// step, whichever is larger).
    #[serde(default = "default_settle_band_m")]
    pub settle_band_m: f64,
}

fn default_steady_s() -> f64 {
    0.1
}
fn default_oscillation_tolerance_m() -> f64 {
    1e-6
}
fn default_settle_band_m() -> f64 {
    2e-6
}

/// An expected metric (`[expect]`): a bound or a boolean.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum Expectation {
    /// The metric must equal this boolean.
    Flag(bool),
    /// The metric must lie within the bounds given.
    Range {
        /// Smallest allowed value.
        #[serde(default)]
        min: Option<f64>,
        /// Largest allowed value.
        #[serde(default)]
        max: Option<f64>,
    },
}

/// The raw hand: [`tau_sim::Hand`] with target positions as offsets from the operating point.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandSpec {
    /// Force profiles, summed (N, world frame).
    #[serde(default)]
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

/// A scenario file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (the output's file names).
    pub name: String,
    /// What it shows.
    pub description: String,
    /// Simulated time (s).
    pub duration_s: f64,
    /// The controller.
    #[serde(default)]
    pub controller: Controller,
    /// Simulation settings.
    #[serde(default)]
    pub simulation: Simulation,
    /// Start pose: TCP offset from the operating point (m); the platform level, at rest.
    #[serde(default)]
    pub start_offset_m: [f64; 3],
    /// Virtual walls.
    #[serde(default)]
    pub wall: Vec<WallSpec>,
    /// Contact thresholds.
    pub contact: Option<ContactSpec>,
    /// The Table 2 servo case (then `wall` must be empty).
    pub servo: Option<ServoSpec>,
    /// The spring–damper wall's parameters.
    pub spring_damper: Option<SpringDamperSpec>,
    /// The hand.
    #[serde(default)]
    pub hand: HandSpec,
    /// Analysis settings.
    pub analysis: Analysis,
    /// Expected metrics, by metrics.json key: what this code measures today, checked by a test (a regression
    /// guard).
    #[serde(default)]
    pub expect: BTreeMap<String, Expectation>,
    /// The acceptance rows, by metrics.json key: evaluated and reported (met or not, with the value) in
    /// `metrics.json` and by the test, never loosened to pass.
    #[serde(default)]
    pub acceptance: BTreeMap<String, Expectation>,
}

/// Why a scenario was rejected.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", file.display())]
pub struct ScenarioError {
    /// The scenario file.
    pub file: PathBuf,
    /// What is wrong, with the key (and from `toml`, the line and column).
    pub message: String,
}

impl Scenario {
    /// Reads and validates a scenario file.
    ///
    /// # Errors
    /// Unreadable file, TOML or schema errors (with line, column and key), invalid values (with the key).
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ScenarioError { file: path.to_path_buf(), message: format!("cannot read the file: {e}") })?;
        Scenario::parse(&text, path)
    }

    /// Parses and validates scenario text; `file` names it in errors.
    ///
    /// # Errors
    /// As [`Scenario::load`].
    pub fn parse(text: &str, file: &Path) -> Result<Scenario, ScenarioError> {
        let err = |message: String| ScenarioError { file: file.to_path_buf(), message };
        let s: Scenario = toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?;
        s.validate().map_err(err)?;
        Ok(s)
    }

    fn validate(&self) -> Result<(), String> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("key `{key}`: must be positive and finite, got {v}"))
            }
        };
        positive("duration_s", self.duration_s)?;
        if self.duration_s > 60.0 {
            return Err(format!("key `duration_s`: at most 60 s, got {}", self.duration_s));
        }
        let sim = &self.simulation;
        if let Some(p) = sim.period_s {
            positive("simulation.period_s", p)?;
        }
        positive("simulation.counts_per_rev", sim.counts_per_rev)?;
        positive("simulation.velocity_filter_hz", sim.velocity_filter_hz)?;
        for (key, v) in [
            ("q_angle", sim.q_angle),
            ("q_velocity", sim.q_velocity),
            ("q_integral", sim.q_integral),
            ("observer_process_noise_rad_per_s2", sim.observer_process_noise_rad_per_s2),
        ] {
            if let Some(q) = v {
                positive(&format!("simulation.{key}"), q)?;
            }
        }
        if sim.substeps == 0 || sim.substeps > 1000 {
            return Err(format!("key `simulation.substeps`: must be 1..=1000, got {}", sim.substeps));
        }
        positive("analysis.steady_s", self.analysis.steady_s)?;
        positive("analysis.oscillation_tolerance_m", self.analysis.oscillation_tolerance_m)?;
        positive("analysis.settle_band_m", self.analysis.settle_band_m)?;
        if !(self.analysis.event_s.is_finite() && (0.0..self.duration_s).contains(&self.analysis.event_s)) {
            return Err(format!("key `analysis.event_s`: must lie in [0, duration_s), got {}", self.analysis.event_s));
        }
        if self.servo.is_some() && !self.wall.is_empty() {
            return Err("key `servo`: the servo case has no walls; remove `[[wall]]` or `[servo]`".into());
        }
        match (self.controller, &self.spring_damper) {
            (Controller::SpringDamper, None) => {
                return Err("key `spring_damper`: required with controller = \"spring-damper\"".into());
            }
            (Controller::SpringDamper, Some(sd)) => {
                positive("spring_damper.stiffness_n_per_m", sd.stiffness_n_per_m)?;
                if !(sd.damping_n_s_per_m.is_finite() && sd.damping_n_s_per_m >= 0.0) {
                    return Err("key `spring_damper.damping_n_s_per_m`: must be finite and ≥ 0".into());
                }
                if self.servo.is_some() {
                    return Err("key `servo`: the spring–damper controller renders walls only".into());
                }
            }
            (Controller::Position, _) => {}
        }
        for (i, w) in self.wall.iter().enumerate() {
            if tau_haptics::Wall::new(w.point_offset_m.into(), w.normal.into()).is_err() {
                return Err(format!("key `wall[{i}]`: point and normal must be finite and the normal non-zero"));
            }
        }
        if let Some(c) = &self.contact {
            c.config().validate().map_err(|e| format!("key `contact`: {e}"))?;
        }
        for (table, key) in
            self.expect.keys().map(|k| ("expect", k)).chain(self.acceptance.keys().map(|k| ("acceptance", k)))
        {
            if !METRIC_KEYS.contains(&key.as_str()) {
                return Err(format!("key `{table}.{key}`: not a metric; known: {}", METRIC_KEYS.join(", ")));
            }
        }
        Ok(())
    }

    /// The control period (s) given the gain file's.
    pub fn period_s(&self, default_s: f64) -> f64 {
        self.simulation.period_s.unwrap_or(default_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MINIMAL: &str = "name = \"x\"\ndescription = \"d\"\nduration_s = 1.0\n[analysis]\nevent_s = 0.5\n";

    fn check_rejected(extra: &str, expected: &str) {
        // Top-level keys must come before the first table.
        let text = if extra.starts_with('[') { format!("{MINIMAL}{extra}") } else { format!("{extra}{MINIMAL}") };
        let e = Scenario::parse(&text, Path::new("s.toml")).expect_err("must be rejected");
        let msg = e.to_string();
        assert!(msg.starts_with("s.toml: "), "{msg}");
        assert!(msg.contains(expected), "{msg} lacks {expected}");
    }

    #[test]
    fn minimal_scenario_has_the_defaults() {
        let s = Scenario::parse(MINIMAL, Path::new("s.toml")).expect("valid");
        assert_eq!(s.simulation.counts_per_rev, COUNTS_PER_REV_DEFAULT);
        assert_eq!(s.simulation.substeps, SUBSTEPS_DEFAULT);
        assert!(s.simulation.quantization && s.simulation.transport_delay && s.simulation.torque_saturation);
        assert_eq!(s.controller, Controller::Position);
    }

    #[test]
    fn rejections_name_the_key() {
        check_rejected("bogus = 1\n", "bogus");
        check_rejected("[simulation]\nsubsteps = 0\n", "simulation.substeps");
        check_rejected("[simulation]\ncounts_per_rev = -1.0\n", "simulation.counts_per_rev");
        check_rejected("[expect]\nnot_a_metric = { max = 1.0 }\n", "expect.not_a_metric");
        check_rejected("controller = \"spring-damper\"\n", "spring_damper");
        check_rejected("[[wall]]\npoint_offset_m = [0.0, 0.0, 0.0]\nnormal = [0.0, 0.0, 0.0]\n", "wall[0]");
        check_rejected("[hand]\nforce = [{ kind = \"step\", force_n = [1.0, 0.0, 0.0] }]\n", "at_s");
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
}
