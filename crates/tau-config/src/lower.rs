//! Raw configuration → validated domain types. Every check names the key it rejects and what is allowed.
//!
//! Not here: parsing (serde does it, `raw.rs` is the schema) or file I/O (`lib.rs`).

use nalgebra::{Unit, Vector3};
use tau_kinematics::{
    Chain, ElbowBranch, ElbowLink, Geometry, Joints, Kinematics, Link, Pose, Rod, SolverSettings, Workspace,
};

use nalgebra::Matrix3;
use tau_dynamics::{BodyParams, ChainParams, DynamicsParams, JointParams};

use crate::error::{SourceMap, num, num_mm};
use crate::raw::{RawBody, RawBranch, RawChain, RawConfig, RawControl, RawDynamics, RawKinematics, RawLimits};
use crate::{ConfigError, ControlSettings};

type Result<T> = std::result::Result<T, ConfigError>;

struct Lower<'a> {
    map: &'a SourceMap<'a>,
}

impl Lower<'_> {
    fn finite(&self, key: &str, v: f64) -> Result<f64> {
        if v.is_finite() { Ok(v) } else { Err(self.map.error(key, "must be a finite number")) }
    }

    fn vec3(&self, key: &str, v: [f64; 3]) -> Result<Vector3<f64>> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(Vector3::from(v))
        } else {
            Err(self.map.error(key, "all three components must be finite numbers"))
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64> {
        if v > 0.0 && v.is_finite() {
            Ok(v)
        } else {
            Err(self.map.error(key, format!("must be a positive finite number, got {}", num(v))))
        }
    }

    /// A unit vector; within 1e-6 of unit length it is normalised, else rejected.
    fn unit(&self, key: &str, v: [f64; 3]) -> Result<Unit<Vector3<f64>>> {
        let v = self.vec3(key, v)?;
        let n = v.norm();
        if (n - 1.0).abs() > 1e-6 {
            return Err(self
                .map
                .error(key, format!("must be a unit vector (its length is {n:.6}); divide it by its length")));
        }
        Ok(Unit::new_normalize(v))
    }

    fn chain(&self, k: usize, raw: &RawChain) -> Result<Chain> {
        let at = |key: &str| format!("geometry.chain[{}].{key}", k + 1);
        let link = match (&raw.elbow, &raw.rod) {
            (Some(e), None) => {
                let length_m = self.positive(&at("elbow.length_m"), e.length_m)?;
                let offset_m = self.finite(&at("elbow.offset_m"), e.offset_m)?;
                if offset_m.abs() >= length_m {
                    return Err(self.map.error(
                        &at("elbow.offset_m"),
                        format!("|offset_m| must be less than length_m ({} m), got {}", num(length_m), num(offset_m)),
                    ));
                }
                Link::Elbow(ElbowLink {
                    elbow_in_arm_m: self.vec3(&at("elbow.elbow_in_arm_m"), e.elbow_in_arm_m)?,
                    axis_in_arm: self.unit(&at("elbow.axis_in_arm"), e.axis_in_arm)?,
                    s_in_platform_m: self.vec3(&at("elbow.s_in_platform_m"), e.s_in_platform_m)?,
                    length_m,
                    offset_m,
                    branch: match e.branch {
                        RawBranch::Positive => ElbowBranch::Positive,
                        RawBranch::Negative => ElbowBranch::Negative,
                    },
                })
            }
            (None, Some(rods)) if rods.len() == 2 => {
                let rod = |i: usize| -> Result<Rod> {
                    let r = &rods[i];
                    let at = |key: &str| format!("geometry.chain[{}].rod[{}].{key}", k + 1, i + 1);
                    Ok(Rod {
                        u_in_arm_m: self.vec3(&at("u_in_arm_m"), r.u_in_arm_m)?,
                        s_in_platform_m: self.vec3(&at("s_in_platform_m"), r.s_in_platform_m)?,
                        length_m: self.positive(&at("length_m"), r.length_m)?,
                    })
                };
                Link::TwoRods([rod(0)?, rod(1)?])
            }
            (None, Some(rods)) => {
                return Err(self
                    .map
                    .error(&at("rod"), format!("a chain needs exactly 2 rods (two constraints), got {}", rods.len())));
            }
            (Some(_), Some(_)) => {
                return Err(self.map.error(&at("rod"), "give either `elbow` or two `rod`s, not both"));
            }
            (None, None) => {
                return Err(self.map.error(
                    &format!("geometry.chain[{}]", k + 1),
                    "the chain has no passive link: add a [geometry.chain.elbow] table or two [[geometry.chain.rod]]",
                ));
            }
        };
        Ok(Chain {
            pivot_z_m: self.finite(&at("pivot_z_m"), raw.pivot_z_m)?,
            pivot_in_revolving_m: self.vec3(&at("pivot_in_revolving_m"), raw.pivot_in_revolving_m)?,
            arm_axis_in_revolving: self.unit(&at("arm_axis_in_revolving"), raw.arm_axis_in_revolving)?,
            link,
        })
    }

    fn solver(&self, raw: &RawKinematics) -> Result<SolverSettings> {
        let count = |key: &str, v: u32, max: u32| {
            if (1..=max).contains(&v) {
                Ok(v)
            } else {
                Err(self.map.error(&format!("kinematics.{key}"), format!("must be between 1 and {max}, got {v}")))
            }
        };
        let pos = |key: &str, v: f64| self.positive(&format!("kinematics.{key}"), v);
        let warn = raw.singularity_warn_ratio;
        let refuse = raw.singularity_refuse_ratio;
        if !(0.0..1.0).contains(&refuse) {
            return Err(self
                .map
                .error("kinematics.singularity_refuse_ratio", format!("must be in [0, 1), got {}", num(refuse))));
        }
        if !(refuse..1.0).contains(&warn) {
            return Err(self.map.error(
                "kinematics.singularity_warn_ratio",
                format!("must be in [singularity_refuse_ratio = {}, 1), got {}", num(refuse), num(warn)),
            ));
        }
        Ok(SolverSettings {
            fk_max_iterations: count("fk_max_iterations", raw.fk_max_iterations, 100)?,
            fk_tolerance_m: pos("fk_tolerance_m", raw.fk_tolerance_m)?,
            fk_max_step_m: pos("fk_max_step_m", raw.fk_max_step_m)?,
            fk_max_step_rad: pos("fk_max_step_rad", raw.fk_max_step_rad)?,
            ik_max_iterations: count("ik_max_iterations", raw.ik_max_iterations, 100)?,
            ik_tolerance_m: pos("ik_tolerance_m", raw.ik_tolerance_m)?,
            characteristic_length_m: pos("characteristic_length_m", raw.characteristic_length_m)?,
            singularity_warn_ratio: warn,
            singularity_refuse_ratio: refuse,
            assembly_tolerance_rad: pos("assembly_tolerance_rad", raw.assembly_tolerance_rad)?,
        })
    }
}

impl Lower<'_> {
    fn non_negative(&self, key: &str, v: f64) -> Result<f64> {
        if v >= 0.0 && v.is_finite() {
            Ok(v)
        } else {
            Err(self.map.error(key, format!("must be a finite number >= 0, got {}", num(v))))
        }
    }

    fn body(&self, at: &str, b: &RawBody) -> Result<BodyParams> {
        let rows = b.inertia_kg_m2;
        if !rows.iter().flatten().all(|x| x.is_finite()) {
            return Err(self.map.error(&format!("{at}.inertia_kg_m2"), "all nine entries must be finite (kg*m^2)"));
        }
        Ok(BodyParams {
            mass_kg: self.non_negative(&format!("{at}.mass_kg"), b.mass_kg)?,
            com_m: self.vec3(&format!("{at}.com_m"), b.com_m)?,
            inertia_kg_m2: Matrix3::from_fn(|r, c| rows[r][c]),
        })
    }

    fn dynamics(&self, d: &RawDynamics) -> Result<DynamicsParams> {
        if d.chain.len() != 3 {
            return Err(self
                .map
                .error("dynamics.chain", format!("need exactly 3 [[dynamics.chain]] tables, got {}", d.chain.len())));
        }
        if d.joint.len() != 6 {
            return Err(self.map.error(
                "dynamics.joint",
                format!("need exactly 6 [[dynamics.joint]] tables (joints 1..6), got {}", d.joint.len()),
            ));
        }
        let chain = |k: usize| -> Result<ChainParams> {
            let c = &d.chain[k];
            let at = |f: &str| format!("dynamics.chain[{}].{f}", k + 1);
            let fraction = c.lower_arm_elbow_fraction;
            if !(0.0..=1.0).contains(&fraction) {
                return Err(self
                    .map
                    .error(&at("lower_arm_elbow_fraction"), format!("must lie in [0, 1], got {}", num(fraction))));
            }
            Ok(ChainParams {
                revolving_inertia_kg_m2: self
                    .non_negative(&at("revolving_inertia_kg_m2"), c.revolving_inertia_kg_m2)?,
                upper_arm: self.body(&at("upper_arm"), &c.upper_arm)?,
                lower_arm_mass_kg: self.non_negative(&at("lower_arm_mass_kg"), c.lower_arm_mass_kg)?,
                lower_arm_elbow_fraction: fraction,
            })
        };
        let joint = |j: usize| -> Result<JointParams> {
            let p = &d.joint[j];
            let at = |f: &str| format!("dynamics.joint[{}].{f}", j + 1);
            Ok(JointParams {
                rotor_inertia_kg_m2: self.non_negative(&at("rotor_inertia_kg_m2"), p.rotor_inertia_kg_m2)?,
                viscous_nm_s_per_rad: self.non_negative(&at("viscous_nm_s_per_rad"), p.viscous_nm_s_per_rad)?,
                coulomb_nm: self.non_negative(&at("coulomb_nm"), p.coulomb_nm)?,
            })
        };
        let params = DynamicsParams {
            gravity_m_per_s2: self.non_negative("dynamics.gravity_m_per_s2", d.gravity_m_per_s2)?,
            platform: self.body("dynamics.platform", &d.platform)?,
            chains: [chain(0)?, chain(1)?, chain(2)?],
            joints: [joint(0)?, joint(1)?, joint(2)?, joint(3)?, joint(4)?, joint(5)?],
            coulomb_smoothing_rad_per_s: self
                .positive("dynamics.coulomb_smoothing_rad_per_s", d.coulomb_smoothing_rad_per_s)?,
        };
        // The model's own checks (symmetric, physically realisable inertias), mapped back to the file's keys.
        params.validate().map_err(|e| self.map.error(&params_key(&e.field), e.problem))?;
        Ok(params)
    }

    fn control(&self, c: &RawControl) -> Result<ControlSettings> {
        let period_s = self.positive("control.period_s", c.period_s)?;
        if !(1e-5..=0.1).contains(&period_s) {
            return Err(self
                .map
                .error("control.period_s", format!("must lie in [1e-5, 0.1] s, got {}", num(period_s))));
        }
        Ok(ControlSettings {
            period_s,
            q_velocity: self.non_negative("control.q_velocity", c.q_velocity)?,
            q_angle: self.non_negative("control.q_angle", c.q_angle)?,
            q_integral: self.non_negative("control.q_integral", c.q_integral)?,
            r_torque: self.positive("control.r_torque", c.r_torque)?,
            observer_process_noise_rad_per_s2: self.positive(
                "control.observer_process_noise_rad_per_s2",
                c.observer_process_noise_rad_per_s2.unwrap_or(crate::OBSERVER_PROCESS_NOISE_RAD_PER_S2_DEFAULT),
            )?,
            observer_measurement_noise_rad: self.positive(
                "control.observer_measurement_noise_rad",
                c.observer_measurement_noise_rad.unwrap_or(crate::OBSERVER_MEASUREMENT_NOISE_RAD_DEFAULT),
            )?,
            r_torque_rate: self.non_negative("control.r_torque_rate", c.r_torque_rate.unwrap_or(0.0))?,
            transport_delay_periods: match c.transport_delay_periods.unwrap_or(1) {
                d @ 0..=1 => d,
                d => {
                    return Err(self.map.error(
                        "control.transport_delay_periods",
                        format!(
                            "must be 0 (torque acts within the period it is computed in) or 1 (one period \
                                 after its sample, as over the CAN bus: the drives apply a torque on receipt, in the \
                                 cycle after the SYNC whose sample it was computed from), got {d}"
                        ),
                    ));
                }
            },
            schedule_points_per_axis: match c.schedule_points_per_axis.unwrap_or(0) {
                n @ (0 | 2..=crate::SCHEDULE_POINTS_PER_AXIS_MAX) => n,
                n => {
                    return Err(self.map.error(
                        "control.schedule_points_per_axis",
                        format!(
                            "must be 0 (one design at the operating point) or 2..={} design points per axis of \
                             the workspace box (a gain schedule of n^3 designs, blended at run time), got {n}",
                            crate::SCHEDULE_POINTS_PER_AXIS_MAX
                        ),
                    ));
                }
            },
            gain_file: c.gain_file.clone().into(),
        })
    }

    fn limits(&self, l: &RawLimits) -> Result<[f64; 6]> {
        let mut out = [0.0; 6];
        let max = crate::TORQUE_NM_PHYSICAL_MAX;
        for (j, &v) in l.torque_nm_max.iter().enumerate() {
            if !(v > 0.0 && v.is_finite()) {
                return Err(self.map.error(
                    "limits.torque_nm_max",
                    format!("joint {}: must be a positive finite torque (N*m), got {}", j + 1, num(v)),
                ));
            }
            if v > max {
                return Err(self.map.error(
                    "limits.torque_nm_max",
                    format!(
                        "joint {}: {} N*m is above the physical maximum of {} N*m for the TAU's drives; the limits \
                         are in N*m (not N*mm)",
                        j + 1,
                        num(v),
                        num(max)
                    ),
                ));
            }
            out[j] = v;
        }
        Ok(out)
    }
}

/// `chains[1].upper_arm.mass_kg` (the model's 0-based field path) → `dynamics.chain[2].upper_arm.mass_kg`.
fn params_key(field: &str) -> String {
    let mut out = String::from("dynamics.");
    let mut rest = field;
    for (model, file) in [("chains[", "chain["), ("joints[", "joint[")] {
        if let Some((idx, tail)) = rest.strip_prefix(model).and_then(|t| t.split_once(']')) {
            let i = idx.parse::<usize>().map_or(idx.to_string(), |i| (i + 1).to_string());
            out.push_str(&format!("{file}{i}]"));
            rest = tail;
        }
    }
    out.push_str(rest);
    out
}

/// Everything validated.
pub(crate) struct Lowered {
    pub kinematics: Kinematics,
    pub dynamics: DynamicsParams,
    pub control: ControlSettings,
    pub torque_nm_max: [f64; 6],
}

/// Validates a parsed configuration into domain types.
pub(crate) fn lower_all(map: &SourceMap<'_>, raw: &RawConfig) -> Result<Lowered> {
    let l = Lower { map };
    Ok(Lowered {
        kinematics: lower(map, raw)?,
        dynamics: l.dynamics(&raw.dynamics)?,
        control: l.control(&raw.control)?,
        torque_nm_max: l.limits(&raw.limits)?,
    })
}

/// Validates a parsed configuration into the kinematic model.
/// How far the operating point may lie outside the workspace box (m): rounding only.
const HOME_TOLERANCE_M: f64 = 1e-12;

pub(crate) fn lower(map: &SourceMap<'_>, raw: &RawConfig) -> Result<Kinematics> {
    let l = Lower { map };
    let g = &raw.geometry;
    if g.chain.len() != 3 {
        return Err(map.error(
            "geometry.chain",
            format!("the TAU has exactly 3 chains ([[geometry.chain]] tables), got {}", g.chain.len()),
        ));
    }
    let chains = [l.chain(0, &g.chain[0])?, l.chain(1, &g.chain[1])?, l.chain(2, &g.chain[2])?];
    let half = l.vec3("workspace.half_extent_m", raw.workspace.half_extent_m)?;
    if half.iter().any(|h| *h <= 0.0) {
        return Err(map.error("workspace.half_extent_m", "every half extent must be positive"));
    }
    let geometry = Geometry {
        chains,
        tcp_in_platform_m: l.vec3("geometry.tcp_in_platform_m", g.tcp_in_platform_m)?,
        home: Pose::from_rpy(
            l.vec3("geometry.home.tcp_position_m", g.home.tcp_position_m)?,
            l.vec3("geometry.home.rpy_rad", g.home.rpy_rad)?,
        ),
        workspace: Workspace { center_m: l.vec3("workspace.center_m", raw.workspace.center_m)?, half_extent_m: half },
        solver: l.solver(&raw.kinematics)?,
    };
    let hint = g.home_joints_hint_deg.map(|d| Joints::from(d).map(f64::to_radians));
    let kinematics = Kinematics::with_home_hint(geometry, hint).map_err(|e| {
        if e.location.starts_with("geometry.home") {
            map.error("geometry.home.tcp_position_m", e.message)
        } else {
            map.error("geometry", format!("{}: {}", e.location, e.message))
        }
    })?;
    let geometry = kinematics.geometry();
    let (home, box_) = (geometry.home.position_m, &geometry.workspace);
    if let Some(k) = (0..3).find(|&k| (home[k] - box_.center_m[k]).abs() > box_.half_extent_m[k] + HOME_TOLERANCE_M) {
        let (lo, hi) = (box_.center_m[k] - box_.half_extent_m[k], box_.center_m[k] + box_.half_extent_m[k]);
        return Err(map.error(
            "geometry.home.tcp_position_m",
            format!(
                "the operating point (where the tool starts) is outside the [workspace] box: {} = {} mm, the box \
                 spans {} ..= {} mm (workspace.center_m ± workspace.half_extent_m); the box's faces would push the \
                 tool in with saturated torque and the loop faults beyond them. Move the point into the box, or \
                 move or widen the box",
                ["x", "y", "z"][k],
                num_mm(home[k]),
                num_mm(lo),
                num_mm(hi)
            ),
        ));
    }
    Ok(kinematics)
}
