//! The configuration file's schema as plain serde types: what `config/tau.toml` may contain, key by key.
//! Unknown keys are rejected, and a fixed-length array of the wrong length either way ([`exact`]). Units are SI
//! and part of every key's name.
//!
//! Not here: checks of values (ranges, unit vectors, counts): see `lower.rs`.

use serde::Deserialize;
use tau_kinematics::SolverSettings;

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawConfig {
    /// Device geometry.
    pub geometry: RawGeometry,
    /// The workspace box.
    pub workspace: RawWorkspace,
    /// Solver bounds and singularity thresholds.
    #[serde(default)]
    pub kinematics: RawKinematics,
    /// Masses, inertias, friction.
    pub dynamics: RawDynamics,
    /// Controller design settings.
    pub control: RawControl,
    /// Actuator limits.
    pub limits: RawLimits,
    /// The daemon's real-time thread.
    #[serde(default)]
    pub rt: RawRt,
    /// The daemon's safety chain.
    #[serde(default)]
    pub safety: RawSafety,
    /// The device the daemon drives.
    #[serde(default)]
    pub device: RawDevice,
    /// The daemon's virtual walls (`[[wall]]`).
    #[serde(default)]
    pub wall: Vec<RawWall>,
    /// The daemon's inter-process interface.
    #[serde(default)]
    pub ipc: crate::ipc::RawIpc,
}

/// A rigid body's mass properties.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawBody {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the body's frame (m).
    #[serde(deserialize_with = "exact::array")]
    pub com_m: [f64; 3],
    /// Inertia tensor about the centre of mass, in the body's frame (kg·m²), rows.
    #[serde(deserialize_with = "exact::matrix3")]
    pub inertia_kg_m2: [[f64; 3]; 3],
}

/// `[dynamics]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDynamics {
    /// Gravity along −z (m/s²).
    pub gravity_m_per_s2: f64,
    /// Speed below which Coulomb friction is smoothed (rad/s).
    pub coulomb_smoothing_rad_per_s: f64,
    /// The moving platform with the tool.
    pub platform: RawBody,
    /// `[[dynamics.chain]]`, three.
    pub chain: Vec<RawChainMass>,
    /// `[[dynamics.joint]]`, six.
    pub joint: Vec<RawJointMass>,
}

/// `[[dynamics.chain]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawChainMass {
    /// Revolving platform inertia about the column (kg·m²).
    pub revolving_inertia_kg_m2: f64,
    /// Lower-arm mass (kg).
    pub lower_arm_mass_kg: f64,
    /// Fraction of the lower-arm mass lumped at the elbow (the rest at the spherical joint).
    pub lower_arm_elbow_fraction: f64,
    /// The upper arm.
    pub upper_arm: RawBody,
}

/// `[[dynamics.joint]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawJointMass {
    /// Rotor (and transmission) inertia reflected to the joint (kg·m²).
    pub rotor_inertia_kg_m2: f64,
    /// Viscous friction (N·m·s/rad).
    pub viscous_nm_s_per_rad: f64,
    /// Coulomb friction (N·m).
    pub coulomb_nm: f64,
}

/// `[control]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawControl {
    /// Control period (s).
    pub period_s: f64,
    /// LQR weight on each joint velocity.
    pub q_velocity: f64,
    /// LQR weight on each joint angle.
    pub q_angle: f64,
    /// LQR weight on each integral state.
    pub q_integral: f64,
    /// LQR weight on each torque.
    pub r_torque: f64,
    /// Periods between sampling the encoders and the torque acting (0 or 1); absent: 1.
    #[serde(default)]
    pub transport_delay_periods: Option<u32>,
    /// LQR weight on each torque's change per period (with a transport delay); absent or 0: weigh the torque.
    #[serde(default)]
    pub r_torque_rate: Option<f64>,
    /// Observer process noise: joint acceleration not explained by the commanded torque (rad/s², 1σ).
    #[serde(default)]
    pub observer_process_noise_rad_per_s2: Option<f64>,
    /// Observer measurement noise: encoder angle noise (rad, 1σ).
    #[serde(default)]
    pub observer_measurement_noise_rad: Option<f64>,
    /// Gain schedule: design points per axis of the workspace box (0: one operating point; 2..=9).
    #[serde(default)]
    pub schedule_points_per_axis: Option<u32>,
    /// Gain file written by `tau design`, relative to the configuration file's folder.
    pub gain_file: String,
}

/// `[limits]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLimits {
    /// Largest torque per joint (N·m), joints 1..6.
    #[serde(deserialize_with = "exact::array")]
    pub torque_nm_max: [f64; 6],
}

/// `[geometry]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGeometry {
    /// TCP in the platform frame (m).
    #[serde(deserialize_with = "exact::array")]
    pub tcp_in_platform_m: [f64; 3],
    /// The operating point.
    pub home: RawHome,
    /// Joint angles at the operating point (deg), needed only for chains without a closed-form inverse.
    #[serde(default, deserialize_with = "exact::option")]
    pub home_joints_hint_deg: Option<[f64; 6]>,
    /// `[[geometry.chain]]`, exactly three.
    pub chain: Vec<RawChain>,
}

/// `[geometry.home]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawHome {
    /// TCP position (m).
    #[serde(deserialize_with = "exact::array")]
    pub tcp_position_m: [f64; 3],
    /// Roll, pitch, yaw (rad).
    #[serde(deserialize_with = "exact::array")]
    pub rpy_rad: [f64; 3],
}

/// `[[geometry.chain]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawChain {
    /// Arm pivot height (m).
    pub pivot_z_m: f64,
    /// Arm pivot offset in the revolving frame (m).
    #[serde(deserialize_with = "exact::array")]
    pub pivot_in_revolving_m: [f64; 3],
    /// Arm joint axis in the revolving frame (unit vector).
    #[serde(deserialize_with = "exact::array")]
    pub arm_axis_in_revolving: [f64; 3],
    /// Passive elbow link (give this or two `rod`s).
    pub elbow: Option<RawElbow>,
    /// Two rods (give these or `elbow`).
    pub rod: Option<Vec<RawRod>>,
}

/// Elbow assembly branch.
#[derive(Debug, Deserialize, Clone, Copy)]
#[serde(rename_all = "lowercase")]
pub enum RawBranch {
    /// φ > 0.
    Positive,
    /// φ < 0.
    Negative,
}

/// `[geometry.chain.elbow]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawElbow {
    /// Elbow centre in the upper-arm frame (m).
    #[serde(deserialize_with = "exact::array")]
    pub elbow_in_arm_m: [f64; 3],
    /// Elbow axis in the upper-arm frame (unit vector).
    #[serde(deserialize_with = "exact::array")]
    pub axis_in_arm: [f64; 3],
    /// Spherical joint in the platform frame (m).
    #[serde(deserialize_with = "exact::array")]
    pub s_in_platform_m: [f64; 3],
    /// Elbow centre to spherical joint centre (m).
    pub length_m: f64,
    /// Lateral offset along the elbow axis (m).
    pub offset_m: f64,
    /// Assembly branch.
    pub branch: RawBranch,
}

/// `[[geometry.chain.rod]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRod {
    /// Joint centre on the upper arm (m).
    #[serde(deserialize_with = "exact::array")]
    pub u_in_arm_m: [f64; 3],
    /// Spherical joint in the platform frame (m).
    #[serde(deserialize_with = "exact::array")]
    pub s_in_platform_m: [f64; 3],
    /// Rod length (m).
    pub length_m: f64,
}

/// `[workspace]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawWorkspace {
    /// Box centre (m).
    #[serde(deserialize_with = "exact::array")]
    pub center_m: [f64; 3],
    /// Half edge lengths (m).
    #[serde(deserialize_with = "exact::array")]
    pub half_extent_m: [f64; 3],
}

/// `[kinematics]`; every key optional, defaults from [`SolverSettings::default`].
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RawKinematics {
    /// See [`SolverSettings::fk_max_iterations`].
    pub fk_max_iterations: u32,
    /// See [`SolverSettings::fk_tolerance_m`].
    pub fk_tolerance_m: f64,
    /// See [`SolverSettings::fk_max_step_m`].
    pub fk_max_step_m: f64,
    /// See [`SolverSettings::fk_max_step_rad`].
    pub fk_max_step_rad: f64,
    /// See [`SolverSettings::ik_max_iterations`].
    pub ik_max_iterations: u32,
    /// See [`SolverSettings::ik_tolerance_m`].
    pub ik_tolerance_m: f64,
    /// See [`SolverSettings::characteristic_length_m`].
    pub characteristic_length_m: f64,
    /// See [`SolverSettings::singularity_warn_ratio`].
    pub singularity_warn_ratio: f64,
    /// See [`SolverSettings::singularity_refuse_ratio`].
    pub singularity_refuse_ratio: f64,
    /// See [`SolverSettings::assembly_tolerance_rad`].
    pub assembly_tolerance_rad: f64,
}

impl Default for RawKinematics {
    fn default() -> Self {
        let s = SolverSettings::default();
        RawKinematics {
            fk_max_iterations: s.fk_max_iterations,
            fk_tolerance_m: s.fk_tolerance_m,
            fk_max_step_m: s.fk_max_step_m,
            fk_max_step_rad: s.fk_max_step_rad,
            ik_max_iterations: s.ik_max_iterations,
            ik_tolerance_m: s.ik_tolerance_m,
            characteristic_length_m: s.characteristic_length_m,
            singularity_warn_ratio: s.singularity_warn_ratio,
            singularity_refuse_ratio: s.singularity_refuse_ratio,
            assembly_tolerance_rad: s.assembly_tolerance_rad,
        }
    }
}

/// `[rt]`: the daemon's real-time thread; every key optional (defaults in [`crate::RtSettings::default`]).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawRt {
    /// SCHED_FIFO priority of the loop thread.
    pub priority: Option<u64>,
    /// CPU to pin the loop thread to.
    pub cpu: Option<u64>,
    /// Refuse to run without SCHED_FIFO and locked memory.
    pub required: Option<bool>,
    /// Loop thread stack (bytes).
    pub stack_bytes: Option<u64>,
    /// Stack touched before the first cycle (bytes).
    pub prefault_stack_bytes: Option<u64>,
    /// Cycle records buffered towards the non-real-time side.
    pub ring_capacity: Option<u64>,
}

/// `[safety]`: the daemon's safety chain; every key optional (defaults in [`crate::Safety::default`]).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSafety {
    /// Lower joint limits (rad).
    #[serde(default, deserialize_with = "exact::option")]
    pub joint_rad_min: Option<[f64; 6]>,
    /// Upper joint limits (rad).
    #[serde(default, deserialize_with = "exact::option")]
    pub joint_rad_max: Option<[f64; 6]>,
    /// Joint speed limits (rad/s).
    #[serde(default, deserialize_with = "exact::option")]
    pub joint_velocity_rad_per_s_max: Option<[f64; 6]>,
    /// TCP linear speed limit (m/s).
    pub tcp_velocity_m_per_s_max: Option<f64>,
    /// Slack around the workspace box (m).
    pub workspace_margin_m: Option<f64>,
    /// Soft-start duration (s).
    pub soft_start_s: Option<f64>,
    /// Tolerated cycles without a new encoder sample.
    pub stale_cycles_max: Option<u64>,
    /// Largest plausible joint change per cycle (rad).
    pub encoder_jump_rad_max: Option<f64>,
    /// Overruns within the window that make a fault.
    pub overruns_max: Option<u64>,
    /// The overrun window (cycles).
    pub overrun_window_cycles: Option<u64>,
    /// Stillness threshold (rad/s).
    pub still_rad_per_s_max: Option<f64>,
    /// Still cycles needed to clear a fault.
    pub still_cycles: Option<u64>,
    /// Arm by itself after start and after a cleared fault.
    pub auto_arm: Option<bool>,
}

/// `[device] kind`.
#[derive(Debug, Default, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum RawDeviceKind {
    /// The in-process simulated device (`tau-sim`).
    #[default]
    Sim,
    /// The SocketCAN device (`tau-can`; its settings in `[device.can]`).
    Can,
}

/// `[device]`: which device the daemon drives.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDevice {
    /// `"sim"` (default) or `"can"`.
    #[serde(default)]
    pub kind: RawDeviceKind,
    /// `[device.sim]`.
    #[serde(default)]
    pub sim: RawSimDevice,
    /// `[device.can]`: the SocketCAN device's settings (the schema is `tau-protocol`'s, embedded as is).
    pub can: Option<tau_protocol::config::RawCan>,
}

/// `[device.sim]`; every key optional: unset keys come from the scenario's `[simulation]`, else the defaults.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSimDevice {
    /// A co-simulation scenario (hand, walls, start pose), relative to the configuration file's folder.
    pub scenario: Option<String>,
    /// Encoder counts per joint revolution (all joints).
    pub counts_per_rev: Option<f64>,
    /// Integration steps per control period.
    pub substeps: Option<u64>,
    /// Encoders report whole counts.
    pub quantization: Option<bool>,
    /// One control period of transport delay.
    pub transport_delay: Option<bool>,
    /// The drives saturate at `[limits] torque_nm_max`.
    pub torque_saturation: Option<bool>,
}

/// `[[wall]]`: a virtual wall of the daemon's environment.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawWall {
    /// A point on the surface, offset from the operating point `geometry.home.tcp_position_m` (m).
    #[serde(deserialize_with = "exact::array")]
    pub point_offset_m: [f64; 3],
    /// Outward normal (into free space; any non-zero length).
    #[serde(deserialize_with = "exact::array")]
    pub normal: [f64; 3],
}

/// Deserializers for fixed-length arrays that reject a wrong length both ways ("expected 3 numbers, got 4"):
/// serde's own `[T; N]` rejects too few elements but with TOML silently drops extra ones (even of another type).
pub mod exact {
    use std::fmt;
    use std::marker::PhantomData;

    use serde::de::{self, Deserialize, Deserializer, IgnoredAny, SeqAccess, Visitor};

    /// An array of exactly `N` elements of `T`; `noun` names them in the message ("numbers", "rows").
    struct Exact<T, const N: usize> {
        noun: &'static str,
        _t: PhantomData<T>,
    }

    impl<'de, T: Deserialize<'de>, const N: usize> Visitor<'de> for Exact<T, N> {
        type Value = [T; N];

        fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
            write!(f, "an array of {N} {}", self.noun)
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
            let mut items = Vec::with_capacity(N);
            let mut extra = 0usize;
            loop {
                if items.len() < N {
                    match seq.next_element::<T>()? {
                        Some(x) => items.push(x),
                        None => break,
                    }
                } else if seq.next_element::<IgnoredAny>()?.is_some() {
                    extra += 1;
                } else {
                    break;
                }
            }
            let got = items.len() + extra;
            let wrong = || de::Error::custom(format!("expected {N} {}, got {got}", self.noun));
            if extra > 0 {
                return Err(wrong());
            }
            items.try_into().map_err(|_| wrong())
        }
    }

    fn numbers<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
        d.deserialize_seq(Exact::<f64, N> { noun: "numbers", _t: PhantomData })
    }

    /// `[f64; N]`, exactly `N` numbers.
    ///
    /// # Errors
    /// Too many or too few elements ("expected 3 numbers, got 4"), or one that is not a number.
    pub fn array<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
        numbers(d)
    }

    /// An optional `[f64; N]` (use with `#[serde(default)]`).
    ///
    /// # Errors
    /// As [`array`].
    pub fn option<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<Option<[f64; N]>, D::Error> {
        numbers(d).map(Some)
    }

    /// One row of a matrix: exactly `N` numbers.
    struct Row<const N: usize>([f64; N]);

    impl<'de, const N: usize> Deserialize<'de> for Row<N> {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Row<N>, D::Error> {
            numbers(d).map(Row)
        }
    }

    /// A 3 × 3 matrix as three rows of three numbers.
    pub(crate) fn matrix3<'de, D: Deserializer<'de>>(d: D) -> Result<[[f64; 3]; 3], D::Error> {
        let rows: [Row<3>; 3] = d.deserialize_seq(Exact::<Row<3>, 3> { noun: "rows", _t: PhantomData })?;
        Ok(rows.map(|r| r.0))
    }

    /// Any number of rows of exactly `N` numbers each (`Vec<[f64; N]>`, e.g. waypoints).
    ///
    /// # Errors
    /// As [`array`], for the first row of another length.
    pub fn rows<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<Vec<[f64; N]>, D::Error> {
        Vec::<Row<N>>::deserialize(d).map(|rows| rows.into_iter().map(|r| r.0).collect())
    }
}
