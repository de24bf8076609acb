//! Scripted hands: what the user does to the tool centre point in a scenario. A force profile (step, ramp,
//! sinusoid, or a sum) and/or a spring–damper hand that follows a target trajectory; the force on the TCP is their
//! sum.
//!
//! Not here: the plant the force acts on (`plant.rs`); the scenario file's `[hand]` schema and its checks
//! (`tau_setup::scenario`).

use nalgebra::Vector3;

/// A force that depends on time only.
#[derive(Clone, Debug, PartialEq)]
pub enum ForceProfile {
    /// `force_n` from `at_s` on (zero before).
    Step {
        /// Force (N, world frame).
        force_n: [f64; 3],
        /// Start time (s).
        at_s: f64,
    },
    /// From zero at `start_s` linearly to `force_n` at `start_s + duration_s`, then held.
    Ramp {
        /// Final force (N).
        force_n: [f64; 3],
        /// Start time (s).
        start_s: f64,
        /// Ramp duration (s).
        duration_s: f64,
    },
    /// `offset_n + amplitude_n·sin(2π f (t − start_s))` from `start_s` on.
    Sinusoid {
        /// Constant part (N).
        offset_n: [f64; 3],
        /// Amplitude (N).
        amplitude_n: [f64; 3],
        /// Frequency (Hz).
        frequency_hz: f64,
        /// Start time (s).
        start_s: f64,
    },
    /// `force_n` between `from_s` and `until_s`.
    Window {
        /// Force (N).
        force_n: [f64; 3],
        /// Start (s).
        from_s: f64,
        /// End (s).
        until_s: f64,
    },
}

impl ForceProfile {
    /// The force at time `t_s` (N).
    pub fn at(&self, t_s: f64) -> Vector3<f64> {
        match self {
            ForceProfile::Step { force_n, at_s } => {
                if t_s >= *at_s {
                    Vector3::from(*force_n)
                } else {
                    Vector3::zeros()
                }
            }
            ForceProfile::Ramp { force_n, start_s, duration_s } => {
                let u = if *duration_s > 0.0 {
                    ((t_s - start_s) / duration_s).clamp(0.0, 1.0)
                } else {
                    f64::from(u8::from(t_s >= *start_s))
                };
                Vector3::from(*force_n) * u
            }
            ForceProfile::Sinusoid { offset_n, amplitude_n, frequency_hz, start_s } => {
                if t_s < *start_s {
                    return Vector3::zeros();
                }
                let phase = std::f64::consts::TAU * frequency_hz * (t_s - start_s);
                Vector3::from(*offset_n) + Vector3::from(*amplitude_n) * phase.sin()
            }
            ForceProfile::Window { force_n, from_s, until_s } => {
                if t_s >= *from_s && t_s < *until_s {
                    Vector3::from(*force_n)
                } else {
                    Vector3::zeros()
                }
            }
        }
    }
}

/// A target trajectory for the spring–damper hand: piecewise-linear waypoints (time, position), held after the
/// last one.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    /// Waypoints `[t_s, x_m, y_m, z_m]`, times increasing.
    pub waypoints: Vec<[f64; 4]>,
}

impl Trajectory {
    /// Target position and velocity at `t_s`.
    pub fn at(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let w = &self.waypoints;
        let point = |i: usize| Vector3::new(w[i][1], w[i][2], w[i][3]);
        match w.len() {
            0 => (Vector3::zeros(), Vector3::zeros()),
            1 => (point(0), Vector3::zeros()),
            n => {
                if t_s < w[0][0] {
                    return (point(0), Vector3::zeros());
                }
                for i in 0..n - 1 {
                    let (t0, t1) = (w[i][0], w[i + 1][0]);
                    if t_s < t1 && t1 > t0 {
                        let u = (t_s - t0) / (t1 - t0);
                        let v = (point(i + 1) - point(i)) / (t1 - t0);
                        return (point(i) + (point(i + 1) - point(i)) * u, v);
                    }
                }
                (point(n - 1), Vector3::zeros())
            }
        }
    }
}

/// A hand modelled as a spring and damper between the TCP and a moving target.
#[derive(Clone, Debug, PartialEq)]
pub struct SpringHand {
    /// Stiffness of the hand's grip (N/m).
    pub stiffness_n_per_m: f64,
    /// Damping of the grip (N·s/m).
    pub damping_n_s_per_m: f64,
    /// The target the hand follows.
    pub target: Trajectory,
}

/// The scripted hand: the sum of force profiles and an optional spring–damper hand.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Hand {
    /// Force profiles, summed.
    pub force: Vec<ForceProfile>,
    /// Spring–damper hand following a trajectory.
    pub spring: Option<SpringHand>,
}

impl Hand {
    /// Force on the TCP (N, world frame) at `t_s` for a TCP at `tcp_m` moving at `tcp_velocity_m_per_s`.
    pub fn force(&self, t_s: f64, tcp_m: &Vector3<f64>, tcp_velocity_m_per_s: &Vector3<f64>) -> Vector3<f64> {
        let mut f = self.force.iter().fold(Vector3::zeros(), |acc, p| acc + p.at(t_s));
        if let Some(s) = &self.spring {
            let (target, target_velocity) = s.target.at(t_s);
            f +=
                (target - tcp_m) * s.stiffness_n_per_m + (target_velocity - tcp_velocity_m_per_s) * s.damping_n_s_per_m;
        }
        f
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_have_their_shape() {
        let step = ForceProfile::Step { force_n: [10.0, 0.0, 0.0], at_s: 0.5 };
        assert_eq!(step.at(0.49).x, 0.0);
        assert_eq!(step.at(0.5).x, 10.0);
        let ramp = ForceProfile::Ramp { force_n: [0.0, 4.0, 0.0], start_s: 1.0, duration_s: 2.0 };
        assert_eq!(ramp.at(2.0).y, 2.0);
        assert_eq!(ramp.at(9.0).y, 4.0);
        let sine =
            ForceProfile::Sinusoid { offset_n: [1.0; 3], amplitude_n: [2.0; 3], frequency_hz: 1.0, start_s: 0.0 };
        assert!((sine.at(0.25).z - 3.0).abs() < 1e-12);
    }

    #[test]
    fn spring_hand_pulls_towards_its_target() {
        let hand = Hand {
            force: vec![],
            spring: Some(SpringHand {
                stiffness_n_per_m: 100.0,
                damping_n_s_per_m: 2.0,
                target: Trajectory { waypoints: vec![[0.0, 0.0, 0.0, 0.0], [1.0, 0.1, 0.0, 0.0]] },
            }),
        };
        let f = hand.force(0.5, &Vector3::zeros(), &Vector3::zeros());
        // Target at 0.05 m moving at 0.1 m/s: 100·0.05 + 2·0.1.
        assert!((f.x - 5.2).abs() < 1e-12, "{f:?}");
    }
}
