//! Contact and release of one wall: the thresholds, the events a cycle's penetration and force are classified
//! into, and the state machine Free ⇄ Contact as one pure transition function.
//!
//! ```text
//!   state \ event    Inside         Near           NearPulled                     Outside
//!   Free             Contact{0}     Free           Free                           Free
//!   Contact{k}       Contact{0}     Contact{0}     k+1 ≥ N ? Free : Contact{k+1}  Free
//! ```
//!
//! - **Inside**: penetration > `enter_threshold_m`. Enters contact; in contact it resets the release count.
//! - **Near**: −`escape_distance_m` ≤ penetration ≤ `enter_threshold_m` and the controller is not pulling (or
//!   pulls while the tool is still more than `release_depth_m` inside).
//! - **NearPulled**: −`escape_distance_m` ≤ penetration ≤ `release_depth_m`, and the interaction force along the
//!   outward normal is below −`release_threshold_n`: holding the tool on the surface would take a pull into the
//!   wall, i.e. the user is leaving. `N = release_cycles` such cycles in a row release the wall.
//! - **Outside**: penetration < −`escape_distance_m`: the tool is clearly off the surface (a safety net for a
//!   controller that cannot pull, e.g. at zero torque limit); releases at once.
//!
//! Hysteresis: entering needs a penetration deeper than `enter_threshold_m` (noise around the surface never
//! enters); leaving needs `release_cycles` consecutive pulling cycles at or outside that depth (a force sign
//! flickering faster never releases), so a released wall cannot re-enter in the same or the next cycle without
//! a fresh penetration of more than `enter_threshold_m`. A pull while deeper than `release_depth_m` does not
//! count: the tool is still inside, and the pull is the controller stopping its rebound after an impact, not
//! the user leaving (the `corner` scenario's 37 mm/s touch was released 6 ms after entry at 46 µm inside, and
//! entered again 15 ms later: contact, release, contact).
//!
//! Not here: how the force is obtained and which point the tool is held at (`render.rs`).

/// Thresholds of the contact logic (SI). [`ContactConfig::default`] documents the default values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactConfig {
    /// Penetration beyond which a free wall enters contact (m). Default 30 µm: about five encoder counts at the tool
    /// (6.5 µm along x at the workspace centre), well above count-level noise, and low enough that a 0.13 m/s
    /// touch enters after at most one cycle in the wall (0.1 mm let it in 115 µm at 37 mm/s, and the 26 N the law
    /// then answered with threw it back out).
    pub enter_threshold_m: f64,
    /// Pull into the wall beyond which a cycle counts towards release (N). Default 0.5 N: well below a
    /// deliberate pull-away and above the force ripple of holding still.
    pub release_threshold_n: f64,
    /// Consecutive pulling cycles that release a wall. Default 5 (5 ms at 1 kHz): longer than a force-sign
    /// flicker, short enough that the user does not feel the wall stick.
    pub release_cycles: u32,
    /// Distance outside the surface at which a wall is released whatever the force (m). Default 2 mm, twice the
    /// 1 mm deviation a working controller keeps.
    pub escape_distance_m: f64,
    /// Deepest penetration at which a pull counts towards release (m), in `[0, enter_threshold_m]`. Default
    /// 20 µm: about three encoder counts at the tool, so the count-level noise of a tool held on the surface
    /// while the user pulls away does not reset the release, while the rebound after an impact (the tool still
    /// tens of µm inside) does not release.
    pub release_depth_m: f64,
}

impl Default for ContactConfig {
    fn default() -> Self {
        ContactConfig {
            enter_threshold_m: 3e-5,
            release_threshold_n: 0.5,
            release_cycles: 5,
            escape_distance_m: 2e-3,
            release_depth_m: 2e-5,
        }
    }
}

/// Why a contact configuration was rejected.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum ContactConfigError {
    /// `enter_threshold_m` not positive and finite.
    #[error("enter_threshold_m must be a positive, finite depth in metres, got {0}")]
    EnterThreshold(f64),
    /// `release_threshold_n` negative or not finite.
    #[error("release_threshold_n must be a non-negative, finite force in newtons, got {0}")]
    ReleaseThreshold(f64),
    /// `release_cycles` zero.
    #[error("release_cycles must be at least 1")]
    ReleaseCycles,
    /// `escape_distance_m` not positive and finite.
    #[error("escape_distance_m must be a positive, finite distance in metres, got {0}")]
    EscapeDistance(f64),
    /// `release_depth_m` outside `[0, enter_threshold_m]`.
    #[error("release_depth_m must be a depth in metres from 0 to enter_threshold_m ({enter_threshold_m}), got {value}")]
    ReleaseDepth {
        /// The value given.
        value: f64,
        /// The entry threshold it must not exceed.
        enter_threshold_m: f64,
    },
}

impl ContactConfig {
    /// Checks every threshold.
    ///
    /// # Errors
    /// The first offending value as a [`ContactConfigError`].
    pub fn validate(&self) -> Result<(), ContactConfigError> {
        if !(self.enter_threshold_m.is_finite() && self.enter_threshold_m > 0.0) {
            return Err(ContactConfigError::EnterThreshold(self.enter_threshold_m));
        }
        if !(self.release_threshold_n.is_finite() && self.release_threshold_n >= 0.0) {
            return Err(ContactConfigError::ReleaseThreshold(self.release_threshold_n));
        }
        if self.release_cycles == 0 {
            return Err(ContactConfigError::ReleaseCycles);
        }
        if !(self.escape_distance_m.is_finite() && self.escape_distance_m > 0.0) {
            return Err(ContactConfigError::EscapeDistance(self.escape_distance_m));
        }
        if !(self.release_depth_m >= 0.0 && self.release_depth_m <= self.enter_threshold_m) {
            return Err(ContactConfigError::ReleaseDepth {
                value: self.release_depth_m,
                enter_threshold_m: self.enter_threshold_m,
            });
        }
        Ok(())
    }
}

/// Contact state of one wall.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ContactState {
    /// The wall does not hold the tool.
    #[default]
    Free,
    /// The wall holds the tool on its surface.
    Contact {
        /// Consecutive cycles so far in which holding took a pull into the wall.
        pulled_cycles: u32,
    },
}

impl ContactState {
    /// Whether the wall holds the tool.
    pub fn is_contact(self) -> bool {
        matches!(self, ContactState::Contact { .. })
    }
}

/// What one cycle's penetration and normal force mean for a wall (see the module table).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WallEvent {
    /// Penetration > `enter_threshold_m`.
    Inside,
    /// Within the surface band, not pulled.
    Near,
    /// Within `release_depth_m` of the surface or outside it (up to `escape_distance_m`), pulled into the wall by
    /// more than `release_threshold_n`.
    NearPulled,
    /// More than `escape_distance_m` outside the surface.
    Outside,
}

/// Classifies a cycle for one wall from its penetration depth (m, positive inside) and the interaction force
/// along its outward normal (N, positive pushing the tool out). A NaN penetration neither enters nor escapes
/// (it is judged by the force alone) and a NaN force never pulls. ([`crate::Renderer`] refuses non-finite
/// measurements before classifying.)
pub fn classify(penetration_m: f64, normal_force_n: f64, config: &ContactConfig) -> WallEvent {
    if penetration_m > config.enter_threshold_m {
        WallEvent::Inside
    } else if penetration_m < -config.escape_distance_m {
        WallEvent::Outside
    } else if normal_force_n < -config.release_threshold_n && !(penetration_m > config.release_depth_m) {
        WallEvent::NearPulled
    } else {
        WallEvent::Near
    }
}

/// The state machine of one wall (the module table). Pure: the same inputs always give the same state.
pub fn transition(state: ContactState, event: WallEvent, config: &ContactConfig) -> ContactState {
    match (state, event) {
        (ContactState::Free, WallEvent::Inside) => ContactState::Contact { pulled_cycles: 0 },
        (ContactState::Free, WallEvent::Near | WallEvent::NearPulled | WallEvent::Outside) => ContactState::Free,
        (ContactState::Contact { .. }, WallEvent::Inside | WallEvent::Near) => {
            ContactState::Contact { pulled_cycles: 0 }
        }
        (ContactState::Contact { pulled_cycles }, WallEvent::NearPulled) => {
            let pulled_cycles = pulled_cycles.saturating_add(1);
            if pulled_cycles >= config.release_cycles {
                ContactState::Free
            } else {
                ContactState::Contact { pulled_cycles }
            }
        }
        (ContactState::Contact { .. }, WallEvent::Outside) => ContactState::Free,
    }
}
