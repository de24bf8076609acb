//! Raw scenario → the validated [`Scenario`]: defaults filled in, every value checked, every rejection a
//! [`ConfigError`] at the file, line, column and dotted key it is about (array items numbered from 1, as in the
//! configuration's errors: `wall[1].normal`, `hand.force[2].at_s`), saying what is allowed.
//!
//! Not here: the schema (`raw.rs`), the public types and file I/O (`mod.rs`).

use std::collections::BTreeMap;

use tau_config::{ConfigError, SourceMap, num};
use tau_haptics::{ContactConfig, ContactConfigError};
use tau_sim::{ForceProfile, SpringHand, Trajectory};

use super::raw::{
    RawAnalysis, RawContact, RawController, RawEstimator, RawExpectation, RawForce, RawHand, RawRange, RawScenario,
    RawServo, RawSimulation, RawSpringDamper, RawSpringHand, RawWall,
};
use super::{
    Analysis, Controller, DURATION_S_MAX, Estimator, Expectation, HandSpec, METRIC_KEYS, SETTLE_BAND_M_DEFAULT,
    START_TILT_RAD_MAX, STEADY_S_DEFAULT, SUBSTEPS_MAX, Scenario, ServoSpec, Simulation, SpringDamperSpec, WallSpec,
};

type Result<T> = std::result::Result<T, ConfigError>;

/// The largest hand force per component of one `[[hand.force]]` profile (N): a person pushes a handle with a
/// few hundred newtons at most, and the TAU's joints (≤ `TORQUE_NM_PHYSICAL_MAX`) hold a few tens at the tool.
/// A force of 1e308 N is finite, passes the check for finite numbers and drives the simulated plant to NaN, which
/// the loop then sees as the device gone; refused here, where the file and key can be named.
const HAND_FORCE_N_MAX: f64 = 1000.0;
/// The largest spring-hand stiffness (N/m): a human grip is 1e2 ..= 1e4 N/m.
const HAND_STIFFNESS_N_PER_M_MAX: f64 = 1e5;
/// The largest spring-hand damping (N·s/m).
const HAND_DAMPING_N_S_PER_M_MAX: f64 = 1e3;
/// The largest waypoint offset from the operating point (m): the TAU's whole reach is a few tenths of a metre.
const HAND_OFFSET_M_MAX: f64 = 1.0;

struct Lower<'a> {
    map: &'a SourceMap<'a>,
}

impl Lower<'_> {
    fn error(&self, key: &str, message: impl Into<String>) -> ConfigError {
        self.map.error(key, message)
    }

    /// A finite number with `ok(v)`; `what` says what is allowed.
    fn number(&self, key: &str, v: f64, what: &str, ok: fn(f64) -> bool) -> Result<f64> {
        if v.is_finite() && ok(v) { Ok(v) } else { Err(self.error(key, format!("must be {what}, got {}", num(v)))) }
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64> {
        self.number(key, v, "a finite number", |_| true)
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64> {
        self.number(key, v, "positive and finite", |x| x > 0.0)
    }

    fn non_negative(&self, key: &str, v: f64) -> Result<f64> {
        self.number(key, v, "finite and ≥ 0", |x| x >= 0.0)
    }

    /// Within `[0, duration_s)`: a time during the run.
    fn during(&self, key: &str, v: f64, duration_s: f64) -> Result<f64> {
        if v.is_finite() && (0.0..duration_s).contains(&v) {
            Ok(v)
        } else {
            Err(self.error(key, format!("must lie in [0, duration_s = {}) s, got {}", num(duration_s), num(v))))
        }
    }

    /// [`Lower::vec3`] with every component at most `max` in magnitude; `names` name the components, `why`
    /// says where the bound comes from.
    fn bounded3(
        &self,
        key: &str,
        v: [f64; 3],
        max: f64,
        (names, unit, why): ([&str; 3], &str, &str),
    ) -> Result<[f64; 3]> {
        let v = self.vec3(key, v)?;
        match v.iter().position(|x| x.abs() > max) {
            None => Ok(v),
            Some(i) => Err(self.error(
                key,
                format!(
                    "{} = {} {unit} is beyond ±{} {unit} ({why}); give a smaller value",
                    names[i],
                    num(v[i]),
                    num(max)
                ),
            )),
        }
    }

    /// A hand force (N).
    fn force3(&self, key: &str, v: [f64; 3]) -> Result<[f64; 3]> {
        let why = "HAND_FORCE_N_MAX: no hand pushes that hard, and the simulated plant would overflow to NaN";
        self.bounded3(key, v, HAND_FORCE_N_MAX, (["x", "y", "z"], "N", why))
    }

    /// Finite, ≥ 0 and at most `max`.
    fn at_most(&self, key: &str, v: f64, max: f64, unit: &str, constant: &str) -> Result<f64> {
        let v = self.non_negative(key, v)?;
        if v <= max {
            Ok(v)
        } else {
            Err(self.error(
                key,
                format!("must be at most {} {unit} ({constant}), got {}; give a smaller value", num(max), num(v)),
            ))
        }
    }

    fn vec3(&self, key: &str, v: [f64; 3]) -> Result<[f64; 3]> {
        if v.iter().all(|x| x.is_finite()) {
            Ok(v)
        } else {
            let shown: Vec<String> = v.iter().map(|x| num(*x)).collect();
            Err(self.error(key, format!("all three components must be finite numbers, got [{}]", shown.join(", "))))
        }
    }

    fn simulation(&self, s: &RawSimulation) -> Result<Simulation> {
        let d = Simulation::default();
        let key = |k: &str| format!("simulation.{k}");
        let positive = |k: &str, v: Option<f64>| v.map(|x| self.positive(&key(k), x)).transpose();
        let substeps = s.substeps.unwrap_or(d.substeps);
        if !(1..=SUBSTEPS_MAX).contains(&substeps) {
            return Err(self.error(&key("substeps"), format!("must be 1 ..= {SUBSTEPS_MAX}, got {substeps}")));
        }
        Ok(Simulation {
            period_s: positive("period_s", s.period_s)?,
            substeps,
            counts_per_rev: self.positive(&key("counts_per_rev"), s.counts_per_rev.unwrap_or(d.counts_per_rev))?,
            velocity_filter_hz: self
                .positive(&key("velocity_filter_hz"), s.velocity_filter_hz.unwrap_or(d.velocity_filter_hz))?,
            estimator: match s.estimator {
                None => d.estimator,
                Some(RawEstimator::Observer) => Estimator::Observer,
                Some(RawEstimator::AlphaBeta) => Estimator::AlphaBeta,
            },
            observer_process_noise_rad_per_s2: positive(
                "observer_process_noise_rad_per_s2",
                s.observer_process_noise_rad_per_s2,
            )?,
            r_torque_rate: s.r_torque_rate.map(|x| self.non_negative(&key("r_torque_rate"), x)).transpose()?,
            quantization: s.quantization.unwrap_or(d.quantization),
            transport_delay: s.transport_delay.unwrap_or(d.transport_delay),
            torque_saturation: s.torque_saturation.unwrap_or(d.torque_saturation),
            q_angle: positive("q_angle", s.q_angle)?,
            q_velocity: positive("q_velocity", s.q_velocity)?,
            q_integral: positive("q_integral", s.q_integral)?,
        })
    }

    fn wall(&self, i: usize, w: &RawWall) -> Result<WallSpec> {
        let at = |k: &str| format!("wall[{}].{k}", i + 1);
        let point_offset_m = self.vec3(&at("point_offset_m"), w.point_offset_m)?;
        let normal = self.vec3(&at("normal"), w.normal)?;
        if tau_haptics::Wall::new(point_offset_m.into(), normal.into()).is_err() {
            return Err(self.error(
                &at("normal"),
                "must not be zero (the outward normal, pointing into free space; any length, it is normalised)",
            ));
        }
        let friction = match (w.friction_static, w.friction_kinetic) {
            (None, None) => None,
            (Some(s), Some(k)) => {
                Some(tau_haptics::Friction::new(s, k).map_err(|e| self.error(&at("friction_static"), e.to_string()))?)
            }
            _ => {
                return Err(self.error(
                    &at(if w.friction_static.is_some() { "friction_kinetic" } else { "friction_static" }),
                    "missing: a wall's friction takes both friction_static and friction_kinetic (coefficients in \
                     [0, 2], kinetic ≤ static)",
                ));
            }
        };
        Ok(WallSpec { point_offset_m, normal, friction })
    }

    fn contact(&self, c: Option<&RawContact>) -> Result<ContactConfig> {
        let d = ContactConfig::default();
        let Some(c) = c else { return Ok(d) };
        let config = ContactConfig {
            enter_threshold_m: c.enter_threshold_m.unwrap_or(d.enter_threshold_m),
            release_threshold_n: c.release_threshold_n.unwrap_or(d.release_threshold_n),
            release_cycles: c.release_cycles.unwrap_or(d.release_cycles),
            escape_distance_m: c.escape_distance_m.unwrap_or(d.escape_distance_m),
            release_depth_m: c.release_depth_m.unwrap_or(d.release_depth_m),
        };
        config.validate().map_err(|e| {
            let field = match e {
                ContactConfigError::EnterThreshold(_) => "enter_threshold_m",
                ContactConfigError::ReleaseThreshold(_) => "release_threshold_n",
                ContactConfigError::ReleaseCycles => "release_cycles",
                ContactConfigError::EscapeDistance(_) => "escape_distance_m",
                ContactConfigError::ReleaseDepth { .. } => "release_depth_m",
            };
            // The model's message starts with the field's name, which the key already gives.
            let message = e.to_string();
            let message = message.strip_prefix(field).map_or(message.as_str(), str::trim_start);
            self.error(&format!("contact.{field}"), message)
        })?;
        Ok(config)
    }

    fn servo(&self, s: &RawServo, duration_s: f64) -> Result<ServoSpec> {
        Ok(ServoSpec {
            step_m: self.vec3("servo.step_m", s.step_m)?,
            at_s: self.during("servo.at_s", s.at_s, duration_s)?,
            prefilter_hz: s.prefilter_hz.map(|v| self.positive("servo.prefilter_hz", v)).transpose()?,
        })
    }

    fn spring_damper(&self, s: &RawSpringDamper) -> Result<SpringDamperSpec> {
        Ok(SpringDamperSpec {
            stiffness_n_per_m: self.positive("spring_damper.stiffness_n_per_m", s.stiffness_n_per_m)?,
            damping_n_s_per_m: self.non_negative("spring_damper.damping_n_s_per_m", s.damping_n_s_per_m)?,
        })
    }

    fn force(&self, i: usize, f: &RawForce) -> Result<ForceProfile> {
        let at = |k: &str| format!("hand.force[{}].{k}", i + 1);
        Ok(match *f {
            RawForce::Step { force_n, at_s } => ForceProfile::Step {
                force_n: self.force3(&at("force_n"), force_n)?,
                at_s: self.finite(&at("at_s"), at_s)?,
            },
            RawForce::Ramp { force_n, start_s, duration_s } => ForceProfile::Ramp {
                force_n: self.force3(&at("force_n"), force_n)?,
                start_s: self.finite(&at("start_s"), start_s)?,
                duration_s: self.non_negative(&at("duration_s"), duration_s)?,
            },
            RawForce::Sinusoid { offset_n, amplitude_n, frequency_hz, start_s } => ForceProfile::Sinusoid {
                offset_n: self.force3(&at("offset_n"), offset_n)?,
                amplitude_n: self.force3(&at("amplitude_n"), amplitude_n)?,
                frequency_hz: self.non_negative(&at("frequency_hz"), frequency_hz)?,
                start_s: self.finite(&at("start_s"), start_s)?,
            },
            RawForce::Window { force_n, from_s, until_s } => {
                let from_s = self.finite(&at("from_s"), from_s)?;
                let until_s = self.finite(&at("until_s"), until_s)?;
                if until_s < from_s {
                    return Err(self.error(
                        &at("until_s"),
                        format!("must not be before from_s = {} s, got {}", num(from_s), num(until_s)),
                    ));
                }
                ForceProfile::Window { force_n: self.force3(&at("force_n"), force_n)?, from_s, until_s }
            }
        })
    }

    fn spring_hand(&self, s: &RawSpringHand) -> Result<SpringHand> {
        let key = "hand.spring.target.waypoints";
        let waypoints = &s.target.waypoints;
        if waypoints.is_empty() {
            return Err(self.error(key, "give at least one waypoint [t_s, dx_m, dy_m, dz_m]"));
        }
        for (i, w) in waypoints.iter().enumerate() {
            let at = format!("{key}[{}]", i + 1);
            if !w.iter().all(|x| x.is_finite()) {
                return Err(self.error(&at, "all four entries [t_s, dx_m, dy_m, dz_m] must be finite numbers"));
            }
            let why = "HAND_OFFSET_M_MAX, an offset from the operating point: the TAU reaches a few tenths of a metre";
            self.bounded3(&at, [w[1], w[2], w[3]], HAND_OFFSET_M_MAX, (["dx_m", "dy_m", "dz_m"], "m", why))?;
            if let Some(before) = i.checked_sub(1).map(|j| waypoints[j][0])
                && w[0] < before
            {
                return Err(self.error(
                    &at,
                    format!(
                        "its time {} s is before the previous waypoint's {} s: list the waypoints in time order",
                        num(w[0]),
                        num(before)
                    ),
                ));
            }
        }
        Ok(SpringHand {
            stiffness_n_per_m: self.at_most(
                "hand.spring.stiffness_n_per_m",
                s.stiffness_n_per_m,
                HAND_STIFFNESS_N_PER_M_MAX,
                "N/m",
                "HAND_STIFFNESS_N_PER_M_MAX",
            )?,
            damping_n_s_per_m: self.at_most(
                "hand.spring.damping_n_s_per_m",
                s.damping_n_s_per_m,
                HAND_DAMPING_N_S_PER_M_MAX,
                "N·s/m",
                "HAND_DAMPING_N_S_PER_M_MAX",
            )?,
            target: Trajectory { waypoints: waypoints.clone() },
        })
    }

    fn hand(&self, h: &RawHand) -> Result<HandSpec> {
        Ok(HandSpec {
            force: h.force.iter().enumerate().map(|(i, f)| self.force(i, f)).collect::<Result<_>>()?,
            spring: h.spring.as_ref().map(|s| self.spring_hand(s)).transpose()?,
        })
    }

    fn analysis(&self, a: &RawAnalysis, duration_s: f64) -> Result<Analysis> {
        let positive =
            |k: &str, v: Option<f64>, default: f64| self.positive(&format!("analysis.{k}"), v.unwrap_or(default));
        Ok(Analysis {
            event_s: self.during("analysis.event_s", a.event_s, duration_s)?,
            steady_s: positive("steady_s", a.steady_s, STEADY_S_DEFAULT)?,
            oscillation_tolerance_m: a
                .oscillation_tolerance_m
                .map(|v| self.positive("analysis.oscillation_tolerance_m", v))
                .transpose()?,
            settle_band_m: positive("settle_band_m", a.settle_band_m, SETTLE_BAND_M_DEFAULT)?,
        })
    }

    /// `[expect]` or `[acceptance]` (`table`): known metrics, each a flag or a range with at least one bound.
    fn expectations(
        &self,
        table: &str,
        raw: BTreeMap<String, RawExpectation>,
    ) -> Result<BTreeMap<String, Expectation>> {
        raw.into_iter()
            .map(|(metric, e)| {
                let key = format!("{table}.{metric}");
                if !METRIC_KEYS.contains(&metric.as_str()) {
                    return Err(self.error(&key, format!("not a metric; known: {}", METRIC_KEYS.join(", "))));
                }
                let e = match e {
                    RawExpectation::Flag(b) => Expectation::Flag(b),
                    RawExpectation::Range(RawRange { min, max }) => {
                        let bound = |name: &str, v: Option<f64>| {
                            v.map(|x| self.finite(&format!("{key}.{name}"), x)).transpose()
                        };
                        let (min, max) = (bound("min", min)?, bound("max", max)?);
                        match (min, max) {
                            (None, None) => return Err(self.error(&key, "give `min`, `max` or both")),
                            (Some(lo), Some(hi)) if hi < lo => {
                                return Err(self.error(
                                    &format!("{key}.max"),
                                    format!("must not be below min = {}, got {}", num(lo), num(hi)),
                                ));
                            }
                            _ => {}
                        }
                        Expectation::Range { min, max }
                    }
                };
                Ok((metric, e))
            })
            .collect()
    }
}

/// Validates a parsed scenario; `map` positions the errors in its text.
pub(super) fn lower(map: &SourceMap<'_>, raw: RawScenario) -> Result<Scenario> {
    let l = Lower { map };
    let duration_s = l.positive("duration_s", raw.duration_s)?;
    if duration_s > DURATION_S_MAX {
        return Err(l.error(
            "duration_s",
            format!("at most {} s of simulated time, got {}", num(DURATION_S_MAX), num(duration_s)),
        ));
    }
    let controller = match raw.controller {
        RawController::Position => Controller::Position,
        RawController::SpringDamper => Controller::SpringDamper,
    };
    let simulation = l.simulation(&raw.simulation)?;
    let start_offset_m = l.vec3("start_offset_m", raw.start_offset_m)?;
    let start_rpy_rad = l.vec3("start_rpy_rad", raw.start_rpy_rad)?;
    if let Some(k) = (0..3).find(|&k| start_rpy_rad[k].abs() > START_TILT_RAD_MAX) {
        return Err(l.error(
            "start_rpy_rad",
            format!(
                "{} = {} rad: each angle must lie within ±{START_TILT_RAD_MAX} rad of the operating orientation (the \
                 TAU's parallel chains do not reach much further)",
                ["roll", "pitch", "yaw"][k],
                num(start_rpy_rad[k])
            ),
        ));
    }
    let wall = raw.wall.iter().enumerate().map(|(i, w)| l.wall(i, w)).collect::<Result<Vec<_>>>()?;
    for (i, w) in wall.iter().enumerate() {
        let depth_m = tau_config::depth_inside_wall_m(start_offset_m, w.point_offset_m, w.normal);
        if depth_m > 0.0 {
            return Err(l.error(
                &format!("wall[{}].point_offset_m", i + 1),
                format!(
                    "the start (start_offset_m, from the operating point) is {} mm inside this wall: {}",
                    tau_config::num_mm(depth_m),
                    tau_config::START_INSIDE_WALL_FIX
                ),
            ));
        }
    }
    let contact = l.contact(raw.contact.as_ref())?;
    let servo = raw.servo.as_ref().map(|s| l.servo(s, duration_s)).transpose()?;
    let spring_damper = raw.spring_damper.as_ref().map(|s| l.spring_damper(s)).transpose()?;
    if servo.is_some() && !wall.is_empty() {
        return Err(l.error("servo", "the servo case has no walls; remove the `[[wall]]` tables or `[servo]`"));
    }
    if controller == Controller::SpringDamper {
        if spring_damper.is_none() {
            return Err(l.error(
                "controller",
                "\"spring-damper\" needs a `[spring_damper]` table (stiffness_n_per_m, damping_n_s_per_m)",
            ));
        }
        if servo.is_some() {
            return Err(l.error(
                "servo",
                "the spring–damper controller renders walls only; remove `[servo]` or use controller = \"position\"",
            ));
        }
    }
    let hand = l.hand(&raw.hand)?;
    let analysis = l.analysis(&raw.analysis, duration_s)?;
    Ok(Scenario {
        name: raw.name,
        description: raw.description,
        duration_s,
        controller,
        simulation,
        start_offset_m,
        start_rpy_rad,
        wall,
        contact,
        servo,
        spring_damper,
        hand,
        analysis,
        expect: l.expectations("expect", raw.expect)?,
        acceptance: l.expectations("acceptance", raw.acceptance)?,
    })
}
