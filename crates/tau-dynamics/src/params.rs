//! The mass, inertia and friction parameters of the TAU as plain data, with documented defaults and a validation
//! that names the offending field.
//!
//! Every value is SI with the unit last in its name. The defaults are the a-priori values of
//! `shared/notes/tau-kinematics.md` sections 7 and 8 (there given in mm and kg·mm², converted here), chosen as
//! physically plausible for aluminium links of the G0 geometry; none is measured. Frames: a vector or inertia "in
//! the arm frame" is expressed in the upper-arm frame of `tau-kinematics` (x along the arm from the pivot towards
//! the elbow at θa = 0, y = −arm axis); "in the platform frame" in the moving-platform frame (origin at the
//! platform centre, z up at home).
//!
//! Not here: parsing (that is `tau-config`), geometry (that is `tau_kinematics::Geometry`).

use nalgebra::{Matrix3, Vector3};

/// A rigid body's mass properties.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyParams {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the body's frame (m).
    pub com_m: Vector3<f64>,
    /// Inertia tensor about the centre of mass, in the body's frame (kg·m²). Symmetric, positive semi-definite,
    /// principal moments obeying the triangle inequality.
    pub inertia_kg_m2: Matrix3<f64>,
}

/// Mass parameters of one chain (revolving platform, upper arm, lower arm).
#[derive(Clone, Debug, PartialEq)]
pub struct ChainParams {
    /// Moment of inertia of revolving platform k, with the arm motor's stator and everything else that turns
    /// with it, about the column axis (kg·m²). Default 5.0e-4 (note §8: 500 kg·mm², assumed). The platform's
    /// mass and centre of mass do not enter the model: it turns about a fixed vertical axis, so gravity does no
    /// work on it and the column bearing carries its weight.
    pub revolving_inertia_kg_m2: f64,
    /// Upper arm k (mass, centre of mass and inertia in the arm frame), including the arm-side hardware of the
    /// elbow. Default m = 0.09 kg, COM at (0.0889, 0, 0) m, i.e. a first mass moment m·c = 8.0e-3 kg·m along the
    /// arm, I = diag(2.0e-5, 1.5e-4, 1.5e-4) kg·m² (note §7–8: a 138 × 15 × 10 mm Al bar plus tip hardware,
    /// assumed).
    pub upper_arm: BodyParams,
    /// Mass of lower arm k with its U joint, ball end and bracing link (kg). Default 0.07, 0.07, 0.05 for chains
    /// 1, 2, 3 (note §7: Ø10×1 Al tube, 180 mm, plus joints, assumed). The lower arm is lumped in two point masses
    /// at its ends (see [`ChainParams::lower_arm_elbow_fraction`]); its rotational inertia about its own axis is
    /// neglected.
    pub lower_arm_mass_kg: f64,
    /// Fraction of the lower-arm mass lumped at the elbow (the rest sits at the spherical joint and moves with the
    /// platform), in [0, 1]. Default 0.5 (note §7: the standard parallel-robot simplification, equal halves; exact
    /// for the translational kinetic energy of a uniform rod only to first order).
    pub lower_arm_elbow_fraction: f64,
}

/// Actuator and friction parameters of one active joint.
#[derive(Clone, Debug, PartialEq)]
pub struct JointParams {
    /// Motor rotor (and capstan) inertia reflected to the joint, n²·J_rotor (kg·m²). Default 3.0e-4 (note §8:
    /// 300 kg·mm², e.g. 3 g·cm² rotor behind a 10:1 capstan, assumed).
    pub rotor_inertia_kg_m2: f64,
    /// Viscous friction coefficient at the joint (N·m·s/rad). Default 1.0e-3 (assumed: small, a mechanical time
    /// constant M/b of several seconds, as for a low-friction capstan drive).
    pub viscous_nm_s_per_rad: f64,
    /// Coulomb friction torque at the joint (N·m), smoothed as `coulomb_nm · tanh(q̇ / coulomb_smoothing)`.
    /// Default 0 (off; assumed: capstan drives are nearly free of Coulomb friction).
    pub coulomb_nm: f64,
}

/// The complete dynamic parameter set of the device. See the module documentation for frames and sources.
#[derive(Clone, Debug, PartialEq)]
pub struct DynamicsParams {
    /// Gravitational acceleration along −z of the world frame (m/s²). Default 9.81 (the value the note's reference
    /// torques were computed with). Zero is allowed (gravity off).
    pub gravity_m_per_s2: f64,
    /// The moving platform with the tool and handle, mass properties in the platform frame. Default m = 0.20 kg
    /// at the platform origin (the TCP), I = diag(1.5e-4, 1.5e-4, 3.0e-4) kg·m² (note §7–8: an 8 mm Al triangle of
    /// radius 55 mm ≈ 0.085 kg plus three ball joints and a handle; a 0.2 kg disc of radius 55 mm has exactly
    /// these moments, assumed).
    pub platform: BodyParams,
    /// The three chains, in thesis order.
    pub chains: [ChainParams; 3],
    /// The six active joints, in thesis order (1, 3, 5 column joints; 2, 4, 6 arm joints).
    pub joints: [JointParams; 6],
    /// Velocity scale of the Coulomb smoothing (rad/s): the friction reaches 76 % of `coulomb_nm` at this speed.
    /// Default 0.01 (assumed). Small values make the model stiff: the step must resolve M·v/τ_c.
    pub coulomb_smoothing_rad_per_s: f64,
}

impl Default for DynamicsParams {
    fn default() -> Self {
        const KG_MM2: f64 = 1e-6;
        let chain = |lower_arm_mass_kg: f64| ChainParams {
            revolving_inertia_kg_m2: 500.0 * KG_MM2,
            upper_arm: BodyParams {
                mass_kg: 0.09,
                com_m: Vector3::new(0.0889, 0.0, 0.0),
                inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(20.0, 150.0, 150.0)) * KG_MM2,
            },
            lower_arm_mass_kg,
            lower_arm_elbow_fraction: 0.5,
        };
        let joint = JointParams { rotor_inertia_kg_m2: 300.0 * KG_MM2, viscous_nm_s_per_rad: 1e-3, coulomb_nm: 0.0 };
        DynamicsParams {
            gravity_m_per_s2: 9.81,
            platform: BodyParams {
                mass_kg: 0.20,
                com_m: Vector3::zeros(),
                inertia_kg_m2: Matrix3::from_diagonal(&Vector3::new(150.0, 150.0, 300.0)) * KG_MM2,
            },
            chains: [chain(0.07), chain(0.07), chain(0.05)],
            joints: std::array::from_fn(|_| joint.clone()),
            coulomb_smoothing_rad_per_s: 0.01,
        }
    }
}

/// A parameter that [`DynamicsParams::validate`] rejected.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("dynamics parameter `{field}`: {problem}")]
pub struct ParamsError {
    /// Path of the field, e.g. `chains[2].upper_arm.inertia_kg_m2`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub problem: String,
}

impl DynamicsParams {
    /// Checks every field: finite, masses and inertias physically possible, fractions in range. The error names
    /// the first offending field.
    pub fn validate(&self) -> Result<(), ParamsError> {
        let fail = |field: String, problem: &str| Err(ParamsError { field, problem: problem.to_owned() });
        if !(self.gravity_m_per_s2.is_finite() && self.gravity_m_per_s2 >= 0.0) {
            return fail("gravity_m_per_s2".into(), "must be finite and >= 0 (gravity acts along -z; 0 turns it off)");
        }
        check_body(&self.platform, "platform")?;
        for (k, c) in self.chains.iter().enumerate() {
            let at = |f: &str| format!("chains[{k}].{f}");
            non_negative(c.revolving_inertia_kg_m2, at("revolving_inertia_kg_m2"), "kg·m²")?;
            check_body(&c.upper_arm, &at("upper_arm"))?;
            non_negative(c.lower_arm_mass_kg, at("lower_arm_mass_kg"), "kg")?;
            if !(0.0..=1.0).contains(&c.lower_arm_elbow_fraction) {
                return fail(at("lower_arm_elbow_fraction"), "must lie in [0, 1] (0: all at the spherical joint)");
            }
        }
        for (j, p) in self.joints.iter().enumerate() {
            let at = |f: &str| format!("joints[{j}].{f}");
            non_negative(p.rotor_inertia_kg_m2, at("rotor_inertia_kg_m2"), "kg·m²")?;
            non_negative(p.viscous_nm_s_per_rad, at("viscous_nm_s_per_rad"), "N·m·s/rad")?;
            non_negative(p.coulomb_nm, at("coulomb_nm"), "N·m")?;
        }
        if !(self.coulomb_smoothing_rad_per_s.is_finite() && self.coulomb_smoothing_rad_per_s > 0.0) {
            return fail("coulomb_smoothing_rad_per_s".into(), "must be a positive, finite speed (rad/s)");
        }
        Ok(())
    }
}

fn non_negative(value: f64, field: String, unit: &str) -> Result<(), ParamsError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ParamsError { field, problem: format!("must be finite and >= 0 {unit}, got {value}") })
    }
}

fn check_body(b: &BodyParams, at: &str) -> Result<(), ParamsError> {
    non_negative(b.mass_kg, format!("{at}.mass_kg"), "kg")?;
    let field = || format!("{at}.inertia_kg_m2");
    let problem = |p: &str| ParamsError { field: field(), problem: p.to_owned() };
    if !b.com_m.iter().all(|x| x.is_finite()) {
        return Err(ParamsError { field: format!("{at}.com_m"), problem: "must be finite (m)".into() });
    }
    let i = &b.inertia_kg_m2;
    if !i.iter().all(|x| x.is_finite()) {
        return Err(problem("must be finite (kg·m²)"));
    }
    let scale = i.amax().max(f64::MIN_POSITIVE);
    if (i - i.transpose()).amax() > 1e-9 * scale {
        return Err(problem("must be symmetric"));
    }
    let mut moments = i.symmetric_eigenvalues();
    moments.as_mut_slice().sort_by(f64::total_cmp);
    let tol = 1e-9 * scale;
    if moments[0] < -tol {
        return Err(problem("must be positive semi-definite (a principal moment is negative)"));
    }
    if moments[0] + moments[1] < moments[2] - tol {
        return Err(problem(
            "principal moments violate the triangle inequality I1 + I2 >= I3: no mass distribution has them",
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_note() {
        let p = DynamicsParams::default();
        assert_eq!(p.validate(), Ok(()));
        let u = &p.chains[0].upper_arm;
        assert!((u.mass_kg * u.com_m.x - 8.0e-3).abs() < 1e-5, "first mass moment ≈ 8 kg·mm");
    }

    fn rejected(edit: impl FnOnce(&mut DynamicsParams), field: &str) {
        let mut p = DynamicsParams::default();
        edit(&mut p);
        let err = p.validate().expect_err("must be rejected");
        assert_eq!(err.field, field, "{err}");
        assert!(err.to_string().contains(field));
    }

    #[test]
    fn every_bad_field_is_named() {
        rejected(|p| p.gravity_m_per_s2 = f64::NAN, "gravity_m_per_s2");
        rejected(|p| p.platform.mass_kg = -1.0, "platform.mass_kg");
        rejected(|p| p.platform.com_m.x = f64::INFINITY, "platform.com_m");
        rejected(|p| p.platform.inertia_kg_m2[(0, 1)] = 1e-5, "platform.inertia_kg_m2");
        rejected(|p| p.platform.inertia_kg_m2[(2, 2)] = 1.0, "platform.inertia_kg_m2");
        rejected(|p| p.chains[1].upper_arm.inertia_kg_m2[(0, 0)] = -1e-4, "chains[1].upper_arm.inertia_kg_m2");
        rejected(|p| p.chains[2].lower_arm_elbow_fraction = 1.5, "chains[2].lower_arm_elbow_fraction");
        rejected(|p| p.chains[0].revolving_inertia_kg_m2 = -1.0, "chains[0].revolving_inertia_kg_m2");
        rejected(|p| p.chains[0].lower_arm_mass_kg = f64::NAN, "chains[0].lower_arm_mass_kg");
        rejected(|p| p.joints[5].viscous_nm_s_per_rad = -1.0, "joints[5].viscous_nm_s_per_rad");
        rejected(|p| p.joints[3].rotor_inertia_kg_m2 = -1.0, "joints[3].rotor_inertia_kg_m2");
        rejected(|p| p.joints[0].coulomb_nm = -0.1, "joints[0].coulomb_nm");
        rejected(|p| p.coulomb_smoothing_rad_per_s = 0.0, "coulomb_smoothing_rad_per_s");
    }
}
