//! The reward of Eq. 7-17, every term returned separately.
//!
//! `R = w^I R^I + w^G R^G` (Eq. 7), with
//! * `R^I = w^r r^r + w^v r^v + w^e r^e` (Eq. 9), the imitation reward:
//!   * `r^r = exp(-k_r Σ_links θ_i)` (Eq. 10), `θ_i` the angle (radians) of the rotation between
//!     the simulated and the reference orientation of link `i`;
//!   * `r^v = exp(-k_v Σ_links |ω_i - ω̂_i|)` (Eq. 11), link angular velocities relative to the
//!     palm, rad/s;
//!   * `r^e = exp(-k_e Σ_tips |ρ_i - ρ̂_i|)` (Eq. 12), fingertip positions, metres.
//!
//!   The paper prints the exponents without scales (`k = 1`). With 15 links and 5 tips in SI
//!   units that makes `r^v` vanish (a 1 rad/s error per link gives `e^-15`) and `r^e` flat (1 cm
//!   per tip gives 0.95), so the scales are config, defaulting to `k_r = 1`, `k_v = 0.1`,
//!   `k_e = 20 /m` (the same orders as DeepMimic's).
//! * `R^G = w^ρ r^ρ + w^n r^n + w^c r^c` (Eq. 13), the adaptive penalty:
//!   * **Eq. 14, our reading.** As printed it penalises a fingertip's distance to the object only
//!     while that tip touches, when the distance is zero. The evident intent is the opposite: a
//!     tip that does *not* touch is penalised by its surface distance, normalised by `d_max^ρ`
//!     (config, clipped at 1), averaged over the five tips: `r^ρ = -(1/5) Σ_{i not touching}
//!     min(d_i / d_max^ρ, 1)`, in [-1, 0].
//!   * **Eq. 15, our reading.** "For each fingertip": after phase 0.6, each tip that does not
//!     touch costs 0.2, so five free tips cost 1: `r^n = -0.2 · #{tips not touching}` when
//!     `φ > 0.6`, else 0.
//!   * `r^c = -min(|c - o| / d_max^c, 1)` (Eq. 16), `c` the fingertip centroid (Eq. 17, equal tip
//!     masses), `o` the object's centre of mass.
//! * `w^G` by mode: `ours` ramps it as Eq. 8 (`φ / φ_trans` up to `φ_trans`, then 1);
//!   `deepmimic` has `w^I = w^G = 1`; `imitation` has `w^G = 0`; `adaptation` has `w^I = 0`.
//! * **Not the paper's: the hold reward.** In an episode's hold phase (`[env.hold-phase]`, off by
//!   default) the reward also has `w^h r^h`, `r^h = exp(-d / d^h)`, `d` the object's
//!   displacement relative to the palm since its support was removed: a grip that keeps the
//!   object where it was earns up to `w^h` a step, one that lets it slide earns less, and one that
//!   drops it ends the episode (the object is lost) and earns nothing more.
//! * **Not the paper's: the grasp reward.** With `w-grasp` above 0 (default 0, off), the step at
//!   which the five tips are first all in physical contact (where η is read) also earns
//!   `w^g r^g`, `r^g = exp(-|c - o| / d^g)`, once an episode: the centroid term `r^c` weighs
//!   every step alike, this one the grasp η measures.

use serde::{Deserialize, Serialize};

use crate::EnvError;

/// Which terms the reward uses (paper §6.2.1).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "kebab-case")]
pub enum RewardMode {
    /// Imitation plus the phase-ramped adaptive penalty (Eq. 8). The default.
    #[default]
    Ours,
    /// `w^I = 1`, `w^G = 1`.
    Deepmimic,
    /// `w^I = 1`, `w^G = 0`.
    Imitation,
    /// `w^I = 0`, `w^G = 1`.
    Adaptation,
}

impl std::str::FromStr for RewardMode {
    type Err = EnvError;
    fn from_str(s: &str) -> Result<Self, EnvError> {
        match s {
            "ours" => Ok(RewardMode::Ours),
            "deepmimic" => Ok(RewardMode::Deepmimic),
            "imitation" => Ok(RewardMode::Imitation),
            "adaptation" => Ok(RewardMode::Adaptation),
            _ => Err(EnvError::Config(format!(
                "reward.mode: unknown mode {s:?} (expected ours, deepmimic, imitation or adaptation)"
            ))),
        }
    }
}

/// Reward weights and scales (`[reward]` in a run config).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct RewardConfig {
    /// Which terms are used. Default `ours`.
    pub mode: RewardMode,
    /// `w^r`, rotation reward weight. Default 0.4.
    pub w_rot: f64,
    /// `w^v`, velocity reward weight. Default 0.2.
    pub w_vel: f64,
    /// `w^e`, end-effector reward weight. Default 0.4.
    pub w_end: f64,
    /// `w^ρ`, fingertip distance penalty weight. Default 0.25.
    pub w_dist: f64,
    /// `w^n`, non-contact penalty weight. Default 0.25.
    pub w_contact: f64,
    /// `w^c`, centroid penalty weight. Default 0.5.
    pub w_centroid: f64,
    /// `φ_trans` of Eq. 8. Default 0.4.
    pub phi_trans: f64,
    /// Phase after which free fingertips are penalised (Eq. 15). Default 0.6.
    pub phi_contact: f64,
    /// `k_r`, per radian. Default 1.
    pub k_rot: f64,
    /// `k_v`, per rad/s. Default 0.1.
    pub k_vel: f64,
    /// `k_e`, per metre. Default 20.
    pub k_end: f64,
    /// `d_max^ρ`, metres. Default 0.1.
    pub dist_max: f64,
    /// `d_max^c`, metres. Default 0.1.
    pub centroid_max: f64,
    /// `w^h`, weight of the hold reward during an episode's hold phase (`[env.hold-phase]`;
    /// not the paper's). Default 1.
    pub w_hold: f64,
    /// `d^h`, the hold reward's length scale, metres: `r^h = exp(-d / d^h)`, `d` the object's
    /// displacement relative to the palm since the support was removed. Default 0.005 (the
    /// hold test's threshold).
    pub hold_scale: f64,
    /// `w^g`, weight of the grasp reward `r^g`, earned once an episode at the first step all
    /// five tips are in physical contact (not the paper's). Default 0 (off).
    pub w_grasp: f64,
    /// `d^g`, the grasp reward's length scale, metres: `r^g = exp(-|c - o| / d^g)` at that step.
    /// Default 0.002 (η 3.3% of the λ 0.75 sphere).
    pub grasp_scale: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        RewardConfig {
            mode: RewardMode::Ours,
            w_rot: 0.4,
            w_vel: 0.2,
            w_end: 0.4,
            w_dist: 0.25,
            w_contact: 0.25,
            w_centroid: 0.5,
            phi_trans: 0.4,
            phi_contact: 0.6,
            k_rot: 1.0,
            k_vel: 0.1,
            k_end: 20.0,
            dist_max: 0.1,
            centroid_max: 0.1,
            w_hold: 1.0,
            hold_scale: 0.005,
            w_grasp: 0.0,
            grasp_scale: 0.002,
        }
    }
}

/// What the reward needs from one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardInputs {
    /// Phase `φ` in [0, 1].
    pub phase: f64,
    /// Σ over links of the orientation error angle, radians.
    pub rot_error_sum: f64,
    /// Σ over links of the angular-velocity error norm, rad/s.
    pub vel_error_sum: f64,
    /// Σ over tips of the fingertip position error, metres.
    pub tip_error_sum: f64,
    /// Per tip, the distance from the tip's surface to the object's surface, metres (≥ 0).
    pub tip_surface_dist: [f64; 5],
    /// Per tip, whether it touches the object. The environment passes its proximity reading
    /// (within `contact-tolerance`, [`crate::StepInfo::tip_near`]), a shaping signal; the
    /// metrics use physical contact.
    pub tip_contact: [bool; 5],
    /// `|c - o|`, fingertip centroid to object centre of mass, metres.
    pub centroid_dist: f64,
    /// In the hold phase: the object's displacement relative to the palm since its support was
    /// removed, metres. `None` outside it (no hold reward).
    pub hold_displacement: Option<f64>,
    /// At the first step with all five tips in physical contact (where η is read): `|c - o|`
    /// then, metres. `None` at every other step (no grasp reward).
    pub first_grasp_centroid: Option<f64>,
}

/// Every term of one step's reward; unscaled terms and the weighted total.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct RewardTerms {
    /// `r^r`, in (0, 1].
    pub rot: f64,
    /// `r^v`, in (0, 1].
    pub vel: f64,
    /// `r^e`, in (0, 1].
    pub end: f64,
    /// `r^ρ`, in [-1, 0].
    pub dist: f64,
    /// `r^n`, in [-1, 0].
    pub contact: f64,
    /// `r^c`, in [-1, 0].
    pub centroid: f64,
    /// `r^h`, in (0, 1] during the hold phase, 0 outside it.
    pub hold: f64,
    /// `r^g`, in (0, 1] at the first step with all five tips in contact, 0 at every other.
    pub grasp: f64,
    /// `R^I`.
    pub imitation: f64,
    /// `R^G`.
    pub adaptive: f64,
    /// `w^I` used.
    pub w_imitation: f64,
    /// `w^G` used.
    pub w_adaptive: f64,
    /// `R`.
    pub total: f64,
}

/// Names of the terms, in the order of [`RewardTerms::values`] (for `reward/<term>` logs).
pub const REWARD_TERM_NAMES: [&str; 10] = [
    "rot",
    "vel",
    "end",
    "dist",
    "contact",
    "centroid",
    "imitation",
    "adaptive",
    "hold",
    "grasp",
];

impl RewardTerms {
    /// The terms in [`REWARD_TERM_NAMES`] order.
    pub fn values(&self) -> [f64; 10] {
        [
            self.rot,
            self.vel,
            self.end,
            self.dist,
            self.contact,
            self.centroid,
            self.imitation,
            self.adaptive,
            self.hold,
            self.grasp,
        ]
    }
}

impl RewardConfig {
    /// Checks the weights and scales, naming the field on error.
    pub fn validate(&self) -> Result<(), EnvError> {
        let fields = [
            ("w-rot", self.w_rot),
            ("w-vel", self.w_vel),
            ("w-end", self.w_end),
            ("w-dist", self.w_dist),
            ("w-contact", self.w_contact),
            ("w-centroid", self.w_centroid),
            ("k-rot", self.k_rot),
            ("k-vel", self.k_vel),
            ("k-end", self.k_end),
            ("w-hold", self.w_hold),
            ("w-grasp", self.w_grasp),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EnvError::Config(format!(
                    "reward.{name}: must be finite and >= 0, got {v}"
                )));
            }
        }
        for (name, v) in [
            ("phi-trans", self.phi_trans),
            ("phi-contact", self.phi_contact),
        ] {
            if !(0.0..=1.0).contains(&v) || (name == "phi-trans" && v == 0.0) {
                return Err(EnvError::Config(format!(
                    "reward.{name}: must be in (0, 1], got {v}"
                )));
            }
        }
        for (name, v) in [
            ("dist-max", self.dist_max),
            ("centroid-max", self.centroid_max),
            ("hold-scale", self.hold_scale),
            ("grasp-scale", self.grasp_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(EnvError::Config(format!(
                    "reward.{name}: must be > 0 metres, got {v}"
                )));
            }
        }
        Ok(())
    }

    /// `(w^I, w^G)` at phase `phi` for this mode (Eq. 7-8).
    pub fn weights(&self, phi: f64) -> (f64, f64) {
        match self.mode {
            RewardMode::Ours => (1.0, (phi / self.phi_trans).clamp(0.0, 1.0)),
            RewardMode::Deepmimic => (1.0, 1.0),
            RewardMode::Imitation => (1.0, 0.0),
            RewardMode::Adaptation => (0.0, 1.0),
        }
    }

    /// The reward of one step.
    pub fn reward(&self, x: &RewardInputs) -> RewardTerms {
        let rot = (-self.k_rot * x.rot_error_sum).exp();
        let vel = (-self.k_vel * x.vel_error_sum).exp();
        let end = (-self.k_end * x.tip_error_sum).exp();
        let free = |i: usize| !x.tip_contact[i];
        let dist = -(0..5)
            .filter(|&i| free(i))
            .map(|i| (x.tip_surface_dist[i].max(0.0) / self.dist_max).min(1.0))
            .sum::<f64>()
            / 5.0;
        let contact = if x.phase > self.phi_contact {
            -0.2 * (0..5).filter(|&i| free(i)).count() as f64
        } else {
            0.0
        };
        let centroid = -(x.centroid_dist / self.centroid_max).min(1.0);
        let imitation = self.w_rot * rot + self.w_vel * vel + self.w_end * end;
        let adaptive = self.w_dist * dist + self.w_contact * contact + self.w_centroid * centroid;
        let (wi, wg) = self.weights(x.phase);
        let hold = x
            .hold_displacement
            .map_or(0.0, |d| (-d.max(0.0) / self.hold_scale).exp());
        let grasp = x
            .first_grasp_centroid
            .map_or(0.0, |d| (-d.max(0.0) / self.grasp_scale).exp());
        RewardTerms {
            rot,
            vel,
            end,
            dist,
            contact,
            centroid,
            hold,
            grasp,
            imitation,
            adaptive,
            w_imitation: wi,
            w_adaptive: wg,
            total: wi * imitation + wg * adaptive + self.w_hold * hold + self.w_grasp * grasp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn perfect() -> RewardInputs {
        RewardInputs {
            phase: 0.8,
            rot_error_sum: 0.0,
            vel_error_sum: 0.0,
            tip_error_sum: 0.0,
            tip_surface_dist: [0.0; 5],
            tip_contact: [true; 5],
            centroid_dist: 0.0,
            hold_displacement: None,
            first_grasp_centroid: None,
        }
    }

    #[test]
    fn perfect_imitation_and_grasp() {
        let r = RewardConfig::default().reward(&perfect());
        assert!((r.imitation - 1.0).abs() < 1e-12);
        assert_eq!((r.dist, r.contact, r.centroid), (0.0, 0.0, 0.0));
        assert!((r.total - 1.0).abs() < 1e-12);
    }

    #[test]
    fn free_tips_are_penalised_by_distance_and_count() {
        let mut x = perfect();
        x.tip_contact = [true, false, false, true, true];
        x.tip_surface_dist = [0.0, 0.05, 0.5, 0.0, 0.0];
        let r = RewardConfig::default().reward(&x);
        assert!((r.dist - (-(0.5 + 1.0) / 5.0)).abs() < 1e-12, "{}", r.dist);
        assert!((r.contact - (-0.4)).abs() < 1e-12);
        x.phase = 0.5;
        assert_eq!(
            RewardConfig::default().reward(&x).contact,
            0.0,
            "no contact penalty before phase 0.6"
        );
    }

    #[test]
    fn modes_and_the_phase_ramp() {
        let mut c = RewardConfig::default();
        assert_eq!(c.weights(0.2), (1.0, 0.5));
        assert_eq!(c.weights(0.9), (1.0, 1.0));
        c.mode = RewardMode::Imitation;
        assert_eq!(c.weights(0.9), (1.0, 0.0));
        c.mode = RewardMode::Adaptation;
        assert_eq!(c.weights(0.1), (0.0, 1.0));
        c.mode = RewardMode::Deepmimic;
        assert_eq!(c.weights(0.1), (1.0, 1.0));
        assert!(
            "nope"
                .parse::<RewardMode>()
                .unwrap_err()
                .to_string()
                .contains("reward.mode")
        );
    }

    #[test]
    fn terms_stay_in_range() {
        let x = RewardInputs {
            phase: 1.0,
            rot_error_sum: 3.0,
            vel_error_sum: 50.0,
            tip_error_sum: 0.3,
            tip_surface_dist: [1.0; 5],
            tip_contact: [false; 5],
            centroid_dist: 2.0,
            hold_displacement: None,
            first_grasp_centroid: None,
        };
        let r = RewardConfig::default().reward(&x);
        for v in [r.rot, r.vel, r.end] {
            assert!(v > 0.0 && v <= 1.0);
        }
        assert_eq!((r.dist, r.contact, r.centroid), (-1.0, -1.0, -1.0));
        assert_eq!(r.hold, 0.0, "no hold reward outside the hold phase");
        let held = RewardConfig::default().reward(&RewardInputs {
            hold_displacement: Some(0.005),
            ..x
        });
        assert!((held.hold - (-1.0f64).exp()).abs() < 1e-12);
        assert!(
            (held.total - r.total - held.hold).abs() < 1e-12,
            "w-hold = 1 adds r^h"
        );
        // the grasp reward: off by default, once at the first all-tips step when weighted
        let at_grasp = RewardInputs {
            first_grasp_centroid: Some(0.002),
            ..x
        };
        let off = RewardConfig::default().reward(&at_grasp);
        assert!((off.grasp - (-1.0f64).exp()).abs() < 1e-12);
        assert_eq!(off.total, r.total, "w-grasp = 0 adds nothing");
        let on = RewardConfig {
            w_grasp: 2.0,
            ..Default::default()
        };
        assert!((on.reward(&at_grasp).total - r.total - 2.0 * off.grasp).abs() < 1e-12);
        assert_eq!(on.reward(&x).grasp, 0.0);
        let bad = RewardConfig {
            phi_trans: 0.0,
            ..Default::default()
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("phi-trans")
        );
    }
}
