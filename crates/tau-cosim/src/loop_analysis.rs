//! Linear analysis of the sampled loop as the co-simulation runs it, which the design (`tau-design`) leaves
//! out: one control period of transport delay and the per-joint α–β velocity estimator. The closed loop on the
//! state `[x̃ (12), z (6), p̂ (6), v̂ (6), u_prev (6)]` (plant, integral torque, estimator, delayed torque) is one
//! 36×36 matrix; its spectral radius says whether the gains survive the delay. Used to explain and choose the
//! retuned weights (docs/rendering.md, "Retuning").
//!
//! Not here: the design itself (`tau-design`), the nonlinear co-simulation (`run.rs`).

use nalgebra::DMatrix;

/// Spectral radius of the closed loop `u = −L_v v̂ − L_q q − l_u u_prev + z`, `z⁺ = z + l_i h q` (the law of
/// `tau-law` about a fixed reference), with the α–β estimator of bandwidth `velocity_filter_hz` and, if `delay`,
/// the torque acting one period late. `phi` (12×12), `gamma` (12×6), `l` (6×12), `l_i`, `l_u` (6×6) as in the gain
/// file. `None` for wrong shapes.
#[allow(clippy::too_many_arguments)]
pub fn spectral_radius(
    phi: &DMatrix<f64>,
    gamma: &DMatrix<f64>,
    l: &DMatrix<f64>,
    l_i: &DMatrix<f64>,
    l_u: &DMatrix<f64>,
    period_s: f64,
    velocity_filter_hz: f64,
    delay: bool,
) -> Option<f64> {
    let shapes = [(phi, 12, 12), (gamma, 12, 6), (l, 6, 12), (l_i, 6, 6), (l_u, 6, 6)];
    if shapes.iter().any(|(m, r, c)| m.nrows() != *r || m.ncols() != *c) {
        return None;
    }
    let h = period_s;
    let zeta = (-std::f64::consts::TAU * velocity_filter_hz * h).exp();
    let (alpha, beta) = (1.0 - zeta * zeta, (1.0 - zeta) * (1.0 - zeta) / h);
    const N: usize = 36;
    let (xs, zs, ps, vs, ds) = (0, 12, 18, 24, 30);
    // Rows that pick q, z; the estimator's update p̂⁺ = (1−α)(p̂ + v̂h) + αq, v̂⁺ = v̂ + β(q − p̂ − v̂h).
    let pick = |from: usize| DMatrix::from_fn(6, N, |r, c| f64::from(u8::from(c == from + r)));
    let q = pick(xs + 6);
    let z = pick(zs);
    let p_next = DMatrix::from_fn(6, N, |r, c| {
        if c == ps + r {
            1.0 - alpha
        } else if c == vs + r {
            (1.0 - alpha) * h
        } else if c == xs + 6 + r {
            alpha
        } else {
            0.0
        }
    });
    let v_next = DMatrix::from_fn(6, N, |r, c| {
        if c == vs + r {
            1.0 - beta * h
        } else if c == ps + r {
            -beta
        } else if c == xs + 6 + r {
            beta
        } else {
            0.0
        }
    });
    let l_v = l.columns(0, 6).into_owned();
    let l_q = l.columns(6, 6).into_owned();
    let u = -(&l_v * &v_next) - &l_q * &q - l_u * pick(ds) + &z;
    let mut m = DMatrix::<f64>::zeros(N, N);
    let mut x_next = DMatrix::<f64>::zeros(12, N);
    x_next.view_mut((0, 0), (12, 12)).copy_from(phi);
    if delay {
        x_next.view_mut((0, ds), (12, 6)).copy_from(gamma);
    } else {
        x_next += gamma * &u;
    }
    m.view_mut((ds, 0), (6, N)).copy_from(&u);
    m.view_mut((xs, 0), (12, N)).copy_from(&x_next);
    m.view_mut((zs, 0), (6, N)).copy_from(&(&z + (l_i * h) * &q));
    m.view_mut((ps, 0), (6, N)).copy_from(&p_next);
    m.view_mut((vs, 0), (6, N)).copy_from(&v_next);
    Some(m.complex_eigenvalues().iter().map(|e| e.norm()).fold(0.0, f64::max))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn radius(setup: &tau_setup::Setup, weights: &tau_design::Weights, filter_hz: f64, delay: bool) -> f64 {
        let home = setup.model.platform_pose(&setup.origin());
        let lin = tau_dynamics::linearize(&setup.model, &home, &tau_dynamics::LinearizeOptions::default())
            .expect("linearizes");
        let d = tau_design::design_from_linear(lin, weights).expect("designs");
        let (phi, gamma) = (&d.discrete.phi, &d.discrete.gamma);
        spectral_radius(phi, gamma, &d.lqi.l, &d.lqi.l_i, &d.lqi.l_u, weights.period_s, filter_hz, delay)
            .expect("shapes")
    }

    #[test]
    fn thesis_weights_designed_without_the_delay_are_unstable_behind_it_and_stable_when_designed_with_it() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/tau.toml");
        let setup = tau_setup::Setup::load(&root).expect("setup");
        let thesis = tau_design::Weights {
            period_s: 1e-3,
            q_velocity: 1.0,
            q_angle: 1e6,
            q_integral: 1e8,
            r_torque: 1.0,
            transport_delay_periods: 1,
            r_torque_rate: 0.0,
            observer_process_noise_rad_per_s2: tau_config::OBSERVER_PROCESS_NOISE_RAD_PER_S2_DEFAULT,
            observer_measurement_noise_rad: tau_config::OBSERVER_MEASUREMENT_NOISE_RAD_DEFAULT,
        };
        let filter = tau_setup::scenario::VELOCITY_FILTER_HZ_DEFAULT;
        // And the configuration's own (tuned) weights, with the torque-rate term.
        let configured = tau_design::Weights::of(&setup.config);
        assert!(configured.weighs_rate() && configured.transport_delay_periods == 1, "{configured:?}");
        let unaware = thesis.with_delay(0);
        assert!(radius(&setup, &unaware, filter, false) < 1.0);
        let delayed = radius(&setup, &unaware, filter, true);
        assert!(delayed > 1.1, "{delayed}");
        let aware = radius(&setup, &thesis, filter, true);
        assert!(aware < 1.0, "{aware}");
        let tuned = radius(&setup, &configured, filter, true);
        assert!(tuned < 1.0, "{tuned}");
    }
}
