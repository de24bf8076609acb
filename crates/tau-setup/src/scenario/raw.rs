//! The scenario file's schema as plain serde types: what `config/scenarios/*.toml` may contain, key by key, with
//! the same keys and defaults as ever. Unknown keys are rejected. An absent optional key is `None` here; the
//! lowering fills in its default ([`super::Simulation::default`], the `[analysis]` defaults).
//!
//! Every fixed-length array takes exactly its number of elements, too many as too few ([`exact`], as the
//! configuration file).
//!
//! Not here: checks of values (ranges, finite numbers, keys that need one another) and defaults: see `lower.rs`.

use std::collections::BTreeMap;
use std::fmt;

use serde::Deserialize;
use serde::de::{self, Deserializer, MapAccess, Visitor};
use tau_config::raw::exact;

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    /// Short name (the output's file names).
    pub name: String,
    /// What it shows.
    pub description: String,
    /// Simulated time (s).
    pub duration_s: f64,
    /// The controller (`"position"` when absent).
    #[serde(default)]
    pub controller: RawController,
    /// `[simulation]`, every key optional.
    #[serde(default)]
    pub simulation: RawSimulation,
    /// Start pose: TCP offset from the operating point (m).
    #[serde(default, deserialize_with = "exact::array")]
    pub start_offset_m: [f64; 3],
    /// Start pose: the tool's roll, pitch, yaw relative to the operating orientation (rad).
    #[serde(default, deserialize_with = "exact::array")]
    pub start_rpy_rad: [f64; 3],
    /// `[[wall]]`.
    #[serde(default)]
    pub wall: Vec<RawWall>,
    /// `[contact]`.
    pub contact: Option<RawContact>,
    /// `[servo]`.
    pub servo: Option<RawServo>,
    /// `[spring_damper]`.
    pub spring_damper: Option<RawSpringDamper>,
    /// `[hand]`.
    #[serde(default)]
    pub hand: RawHand,
    /// `[analysis]`.
    pub analysis: RawAnalysis,
    /// `[expect]`, by metrics.json key.
    #[serde(default)]
    pub expect: BTreeMap<String, RawExpectation>,
    /// `[acceptance]`, by metrics.json key.
    #[serde(default)]
    pub acceptance: BTreeMap<String, RawExpectation>,
}

/// `controller`.
#[derive(Clone, Copy, Debug, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawController {
    /// `"position"`.
    #[default]
    Position,
    /// `"spring-damper"`.
    SpringDamper,
}

/// `[simulation] estimator`.
#[derive(Clone, Copy, Debug, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum RawEstimator {
    /// `"observer"`.
    Observer,
    /// `"alpha-beta"`.
    AlphaBeta,
}

/// `[simulation]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSimulation {
    /// Control period (s).
    pub period_s: Option<f64>,
    /// Integration steps per control period.
    pub substeps: Option<u32>,
    /// Encoder counts per joint revolution.
    pub counts_per_rev: Option<f64>,
    /// Bandwidth of the α–β velocity estimator (Hz).
    pub velocity_filter_hz: Option<f64>,
    /// The position controller's state estimate.
    pub estimator: Option<RawEstimator>,
    /// Observer process noise (rad/s²).
    pub observer_process_noise_rad_per_s2: Option<f64>,
    /// LQR weight on the torque's change per period.
    pub r_torque_rate: Option<f64>,
    /// Encoders report whole counts.
    pub quantization: Option<bool>,
    /// One control period of transport delay.
    pub transport_delay: Option<bool>,
    /// The drives saturate at the torque limits.
    pub torque_saturation: Option<bool>,
    /// LQR weight on the joint angles.
    pub q_angle: Option<f64>,
    /// LQR weight on the joint velocities.
    pub q_velocity: Option<f64>,
    /// LQR weight on the integral states.
    pub q_integral: Option<f64>,
}

/// `[[wall]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawWall {
    /// A point on the surface, offset from the operating point (m).
    #[serde(deserialize_with = "exact::array")]
    pub point_offset_m: [f64; 3],
    /// Outward normal (any length).
    #[serde(deserialize_with = "exact::array")]
    pub normal: [f64; 3],
    /// Surface friction (both or neither): μ_s.
    pub friction_static: Option<f64>,
    /// μ_k.
    pub friction_kinetic: Option<f64>,
}

/// `[contact]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawContact {
    /// Penetration that enters contact (m).
    pub enter_threshold_m: Option<f64>,
    /// Pull that counts towards release (N).
    pub release_threshold_n: Option<f64>,
    /// Consecutive pulling cycles that release.
    pub release_cycles: Option<u32>,
    /// Distance outside the surface that releases (m).
    pub escape_distance_m: Option<f64>,
    /// Deepest penetration at which a pull counts towards release (m).
    pub release_depth_m: Option<f64>,
}

/// `[servo]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawServo {
    /// The TCP step (m).
    #[serde(deserialize_with = "exact::array")]
    pub step_m: [f64; 3],
    /// When the reference steps (s).
    pub at_s: f64,
    /// Natural frequency of the reference prefilter (Hz); absent: the raw step.
    pub prefilter_hz: Option<f64>,
}

/// `[spring_damper]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSpringDamper {
    /// Wall stiffness (N/m).
    pub stiffness_n_per_m: f64,
    /// Wall damping (N·s/m).
    pub damping_n_s_per_m: f64,
}

/// `[analysis]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawAnalysis {
    /// The event the metrics are measured from (s).
    pub event_s: f64,
    /// Length of the final steady window (s).
    pub steady_s: Option<f64>,
    /// Smallest penetration swing that counts as a reversal (m).
    pub oscillation_tolerance_m: Option<f64>,
    /// Settling band (m).
    pub settle_band_m: Option<f64>,
}

/// An `[expect]` or `[acceptance]` value: `true`/`false`, or `{ min = …, max = … }`.
#[derive(Debug)]
pub(super) enum RawExpectation {
    /// The metric must equal this boolean.
    Flag(bool),
    /// The metric must lie within these bounds.
    Range(RawRange),
}

/// By the value's type, not `untagged`: a wrong type, or a wrong key inside the range, is then reported at its
/// own key with the parser's message (untagged enums only say that no variant matched, with no key).
impl<'de> Deserialize<'de> for RawExpectation {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<RawExpectation, D::Error> {
        struct Expected;
        impl<'de> Visitor<'de> for Expected {
            type Value = RawExpectation;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("`true`, `false` or a range `{ min = …, max = … }` (either bound or both)")
            }

            fn visit_bool<E: de::Error>(self, flag: bool) -> Result<RawExpectation, E> {
                Ok(RawExpectation::Flag(flag))
            }

            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<RawExpectation, A::Error> {
                RawRange::deserialize(de::value::MapAccessDeserializer::new(map)).map(RawExpectation::Range)
            }
        }
        deserializer.deserialize_any(Expected)
    }
}

/// `{ min = …, max = … }`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawRange {
    /// Smallest allowed value.
    pub min: Option<f64>,
    /// Largest allowed value.
    pub max: Option<f64>,
}

/// `[hand]`.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawHand {
    /// `[[hand.force]]`, summed.
    #[serde(default)]
    pub force: Vec<RawForce>,
    /// `[hand.spring]`.
    pub spring: Option<RawSpringHand>,
}

/// `[[hand.force]]`, by `kind`.
#[derive(Debug, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub(super) enum RawForce {
    /// `force_n` from `at_s` on.
    Step {
        /// Force (N, world frame).
        #[serde(deserialize_with = "exact::array")]
        force_n: [f64; 3],
        /// Start time (s).
        at_s: f64,
    },
    /// From zero at `start_s` linearly to `force_n` over `duration_s`, then held.
    Ramp {
        /// Final force (N).
        #[serde(deserialize_with = "exact::array")]
        force_n: [f64; 3],
        /// Start time (s).
        start_s: f64,
        /// Ramp duration (s).
        duration_s: f64,
    },
    /// `offset_n + amplitude_n·sin(2π f (t − start_s))` from `start_s` on.
    Sinusoid {
        /// Constant part (N).
        #[serde(deserialize_with = "exact::array")]
        offset_n: [f64; 3],
        /// Amplitude (N).
        #[serde(deserialize_with = "exact::array")]
        amplitude_n: [f64; 3],
        /// Frequency (Hz).
        frequency_hz: f64,
        /// Start time (s).
        start_s: f64,
    },
    /// `force_n` between `from_s` and `until_s`.
    Window {
        /// Force (N).
        #[serde(deserialize_with = "exact::array")]
        force_n: [f64; 3],
        /// Start (s).
        from_s: f64,
        /// End (s).
        until_s: f64,
    },
}

/// `[hand.spring]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSpringHand {
    /// Grip stiffness (N/m).
    pub stiffness_n_per_m: f64,
    /// Grip damping (N·s/m).
    pub damping_n_s_per_m: f64,
    /// `[hand.spring.target]`.
    pub target: RawTrajectory,
}

/// `[hand.spring.target]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTrajectory {
    /// Waypoints `[t_s, dx_m, dy_m, dz_m]`, offsets from the operating point.
    #[serde(deserialize_with = "exact::rows")]
    pub waypoints: Vec<[f64; 4]>,
}
