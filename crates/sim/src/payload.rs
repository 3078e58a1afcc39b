//! Payloads held by the robot (3.3, 4.6): a rigid mass with inertia in one hand, split between
//! both hands, or a plank across both forearms (4.6.2.4).

use ballbot_model::ballbot::{forearm_point, Arm};
use ballbot_model::{FrameId, Inertia, Model, Se3};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::error::SimError;

/// Where a payload is held.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Attachment {
    LeftHand,
    RightHand,
    /// One object held by both hands; modelled as two halves, one at each end effector
    /// (the closed kinematic loop of the object is not modelled).
    BothHands,
    /// A plank resting across both forearms; two halves at the points `SimConfig::plank_at` of
    /// the way from elbow to wrist (`ballbot_model::ballbot::forearm_point`).
    Forearms,
}

impl Attachment {
    pub const ALL: [Attachment; 4] =
        [Attachment::LeftHand, Attachment::RightHand, Attachment::BothHands, Attachment::Forearms];

    pub fn parse(s: &str) -> Option<Attachment> {
        match s {
            "left" | "left_hand" => Some(Attachment::LeftHand),
            "right" | "right_hand" => Some(Attachment::RightHand),
            "both" | "both_hands" => Some(Attachment::BothHands),
            "forearms" => Some(Attachment::Forearms),
            _ => None,
        }
    }
    pub fn name(&self) -> &'static str {
        match self {
            Attachment::LeftHand => "left_hand",
            Attachment::RightHand => "right_hand",
            Attachment::BothHands => "both_hands",
            Attachment::Forearms => "forearms",
        }
    }
    pub(crate) fn index(&self) -> usize {
        match self {
            Attachment::LeftHand => 0,
            Attachment::RightHand => 1,
            Attachment::BothHands => 2,
            Attachment::Forearms => 3,
        }
    }
}

/// A rigid payload: mass, COM and rotational inertia about the COM, in the frame it is held
/// in (the end-effector frame for hands, the forearm link frame for the plank).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Payload {
    pub mass: f64,
    pub com: Vector3<f64>,
    pub inertia: Matrix3<f64>,
}

impl Payload {
    /// A point mass at the frame origin.
    pub fn point(mass: f64) -> Payload {
        Payload { mass, com: Vector3::zeros(), inertia: Matrix3::zeros() }
    }
    /// A solid box of the given side lengths centred at `com`.
    pub fn solid_box(mass: f64, size: [f64; 3], com: Vector3<f64>) -> Payload {
        let [a, b, c] = size;
        let k = mass / 12.0;
        Payload {
            mass,
            com,
            inertia: Matrix3::from_diagonal(&Vector3::new(
                k * (b * b + c * c),
                k * (a * a + c * c),
                k * (a * a + b * b),
            )),
        }
    }

    /// Reject a non-physical payload: mass not positive and finite, non-finite COM, an
    /// inertia not symmetric positive semi-definite or against the triangle inequality.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |reason: String| Err(SimError::InvalidPayload { reason });
        if !(self.mass.is_finite() && self.mass > 0.0) {
            return bad(format!("mass {} must be positive and finite", self.mass));
        }
        if !self.com.iter().all(|x| x.is_finite()) {
            return bad("COM is not finite".into());
        }
        if !self.inertia.iter().all(|x| x.is_finite()) {
            return bad("inertia is not finite".into());
        }
        if (self.inertia - self.inertia.transpose()).amax() > 1e-12 * self.inertia.amax().max(1.0) {
            return bad("inertia is not symmetric".into());
        }
        let e = SymmetricEigen::new(self.inertia).eigenvalues;
        let mut m = [e[0], e[1], e[2]];
        m.sort_by(|a, b| a.total_cmp(b));
        let tol = 1e-9 * m[2].abs().max(1e-12);
        if m[0] < -tol || m[0] + m[1] < m[2] - tol {
            return bad(format!("inertia principal moments {m:?} are not physical"));
        }
        Ok(())
    }

    pub(crate) fn scaled(&self, s: f64) -> Payload {
        Payload { mass: self.mass * s, com: self.com, inertia: self.inertia * s }
    }

    /// This payload as an inertia of the body that carries frame `placement`.
    pub(crate) fn in_body(&self, placement: &Se3) -> Inertia {
        placement.act_inertia(&Inertia::new(self.mass, self.com, self.inertia))
    }
}

/// The frames a payload can sit on, resolved once for a model.
#[derive(Clone, Copy, Debug)]
pub(crate) struct PayloadSites {
    /// (body, placement of the holding point in the body) for left and right.
    pub hands: [(usize, Se3); 2],
    pub forearms: [(usize, Se3); 2],
}

impl PayloadSites {
    /// The sites on `model`, the plank `plank_at` of the way from elbow to wrist.
    pub fn new(model: &Model, plank_at: f64) -> Result<PayloadSites, SimError> {
        let site = |name: &str| -> Result<(usize, Se3), SimError> {
            let id: FrameId = model.frame_id(name).ok_or_else(|| SimError::UnknownFrame { name: name.to_owned() })?;
            let f = &model.frames()[id];
            Ok((f.body, f.placement))
        };
        let forearm = |arm: Arm| -> Result<(usize, Se3), SimError> {
            let (frame, point) = forearm_point(model, arm, plank_at)?;
            let f = &model.frames()[frame];
            Ok((f.body, Se3::new(f.placement.rot, f.placement.act_point(&point))))
        };
        Ok(PayloadSites {
            hands: [site("ee_left")?, site("ee_right")?],
            forearms: [forearm(Arm::Left)?, forearm(Arm::Right)?],
        })
    }
}
