//! Props the robot handles, with their contact physics: a box squeezed between the hands
//! ([`BoxContact`], 4.6.1.3 and 5.5.3) and a free object resting on a palm ([`FreeObject`],
//! 5.5.1 and 5.5.2). Each is stepped once per control tick by the scenario that scripts it.

use nalgebra::{UnitQuaternion, Vector3};

use crate::error::SimError;
use crate::payload::{Attachment, Payload};
use crate::sim::Sim;

/// A positive finite number, or an error naming the prop's `field`.
fn positive(field: &'static str, value: f64) -> Result<f64, SimError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(SimError::InvalidConfig { field, reason: format!("{value} must be positive and finite") })
    }
}

/// The box between the hands: its sides push each hand out with `k (w - s)` along the
/// object's y axis when the hands' separation `s` is below the width `w`; it is lifted with
/// the hands (a payload split between them) once friction can carry it, `2 mu f_n >= m g`,
/// and dropped when it no longer can.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoxContact {
    mass: f64,
    stiffness: f64,
    mu: f64,
    width: f64,
    grasped: bool,
    dropped: bool,
    squeeze_max: f64,
    squeeze_min_lifted: f64,
}

impl BoxContact {
    /// A box of `mass` (kg; 0: a weightless box that is never lifted) with sides of
    /// `stiffness` (N/m) and friction `mu` against the hands; its width is 0 until
    /// [`BoxContact::set_width`] places it between the hands.
    pub fn new(mass: f64, stiffness: f64, mu: f64) -> Result<BoxContact, SimError> {
        if !(mass.is_finite() && mass >= 0.0) {
            return Err(SimError::InvalidConfig {
                field: "box mass",
                reason: format!("{mass} kg must be finite and not negative"),
            });
        }
        Ok(BoxContact {
            mass,
            stiffness: positive("box contact stiffness", stiffness)?,
            mu: positive("box friction coefficient", mu)?,
            width: 0.0,
            grasped: false,
            dropped: false,
            squeeze_max: 0.0,
            squeeze_min_lifted: f64::INFINITY,
        })
    }

    /// Place the box: its width between the sides the hands touch (m).
    pub fn set_width(&mut self, width: f64) {
        self.width = width;
    }

    pub fn width(&self) -> f64 {
        self.width
    }
    pub fn mass(&self) -> f64 {
        self.mass
    }

    /// One control tick of `period` (s): push the hands (`ee_left`, `ee_right`, at
    /// `hands`) apart with the box's sides along `across` (unit, from the right hand towards
    /// the left); grasp the box if `may_grasp` and friction carries it, or drop it. Returns
    /// the normal force (N).
    pub fn step(
        &mut self,
        sim: &mut Sim,
        hands: [Vector3<f64>; 2],
        across: &Vector3<f64>,
        may_grasp: bool,
        period: f64,
    ) -> Result<f64, SimError> {
        let [left, right] = hands;
        let separation = (left - right).dot(across);
        let normal = (self.stiffness * (self.width - separation)).max(0.0);
        if normal > 0.0 {
            let f = across * normal;
            sim.push("ee_left", [f.x, f.y, f.z, 0.0, 0.0, 0.0], period)?;
            sim.push("ee_right", [-f.x, -f.y, -f.z, 0.0, 0.0, 0.0], period)?;
        }
        self.squeeze_max = self.squeeze_max.max(normal);
        let weight = self.mass * sim.plant().model().gravity().norm();
        let carried = 2.0 * self.mu * normal >= weight;
        if !self.grasped && may_grasp && carried && self.mass > 0.0 {
            sim.add_payload(Attachment::BothHands, Payload::point(self.mass))?;
            self.grasped = true;
        }
        if self.grasped && !self.dropped {
            self.squeeze_min_lifted = self.squeeze_min_lifted.min(normal);
            if !carried {
                sim.remove_payload(Attachment::BothHands)?;
                self.dropped = true;
            }
        }
        Ok(normal)
    }

    /// The box is in the hands: grasped and not dropped.
    pub fn held(&self) -> bool {
        self.grasped && !self.dropped
    }

    /// The largest normal force on the sides so far (N).
    pub fn squeeze_max(&self) -> f64 {
        self.squeeze_max
    }

    /// The least normal force while the box was lifted (N); `None` if it never was.
    pub fn squeeze_min_lifted(&self) -> Option<f64> {
        Some(self.squeeze_min_lifted).filter(|f| f.is_finite())
    }
}

/// A free object resting on a palm (5.5.1, 5.5.2): it stays if the contact force it needs,
/// `f = m (a - g)` with `a` the palm's acceleration, lies inside the friction cone
/// (`|f_t| <= mu f_n`) and inside the tipping limit (`|f_t| <= (r / h) f_n`, base radius `r`,
/// centre of mass height `h`); `f_n` along the palm normal (the hand axis that pointed up at
/// the start). The palm acceleration is the difference of the hand velocity low-passed over
/// `tau` (the object does not feel contact chatter faster than that).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FreeObject {
    limit: f64,
    gravity: Vector3<f64>,
    normal_in_hand: Vector3<f64>,
    last_velocity: Option<Vector3<f64>>,
    accel: Vector3<f64>,
    tau: f64,
    ratio_max: f64,
    tilt_max: f64,
}

/// Time constant of the palm acceleration the object feels (s).
const FREE_OBJECT_TAU: f64 = 0.02;

impl FreeObject {
    /// An object with friction `mu`, base radius `radius` (m) and centre of mass `height`
    /// (m) above the palm, put on the palm of orientation `palm` now, under `sim`'s gravity.
    pub fn new(
        sim: &Sim,
        mu: f64,
        radius: f64,
        height: f64,
        palm: &UnitQuaternion<f64>,
    ) -> Result<FreeObject, SimError> {
        let mu = positive("object friction coefficient", mu)?;
        let radius = positive("object base radius", radius)?;
        let height = positive("object centre of mass height", height)?;
        // The hand axis closest to the world's up.
        let axes = [Vector3::x(), Vector3::y(), Vector3::z(), -Vector3::x(), -Vector3::y(), -Vector3::z()];
        let normal_in_hand =
            axes.iter().copied().max_by(|a, b| (palm * a).z.total_cmp(&(palm * b).z)).unwrap_or(Vector3::z());
        Ok(FreeObject {
            limit: mu.min(radius / height),
            gravity: sim.plant().model().gravity(),
            normal_in_hand,
            last_velocity: None,
            accel: Vector3::zeros(),
            tau: FREE_OBJECT_TAU,
            ratio_max: 0.0,
            tilt_max: 0.0,
        })
    }

    /// One control tick of `period` (s): the palm's orientation and its origin's linear
    /// velocity now.
    pub fn step(&mut self, palm: &UnitQuaternion<f64>, velocity: &Vector3<f64>, period: f64) {
        if let Some(v0) = self.last_velocity {
            let raw = (velocity - v0) / period;
            self.accel += (raw - self.accel) * (period / (self.tau + period));
        }
        self.last_velocity = Some(*velocity);
        let f = self.accel - self.gravity;
        let n = palm * self.normal_in_hand;
        let fn_ = f.dot(&n);
        let ft = (f - n * fn_).norm();
        let ratio = if fn_ > 0.0 { ft / fn_ } else { f64::INFINITY };
        self.ratio_max = self.ratio_max.max(ratio);
        self.tilt_max = self.tilt_max.max(ft.atan2(fn_));
    }

    /// The largest ratio of tangential to normal contact force so far.
    pub fn force_ratio_max(&self) -> f64 {
        self.ratio_max
    }
    /// The ratio beyond which the object slides or tips: `min(mu, r / h)`.
    pub fn force_ratio_limit(&self) -> f64 {
        self.limit
    }
    /// The largest tilt of the contact force from the palm normal so far (rad).
    pub fn tilt_max(&self) -> f64 {
        self.tilt_max
    }
    /// The object neither slid nor tipped.
    pub fn stayed(&self) -> bool {
        self.ratio_max <= self.limit
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SimConfig;
    use crate::Variant;

    fn sim() -> Sim {
        Sim::new(SimConfig::exact(Variant::SevenDof)).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn a_box_squeezed_hard_enough_is_lifted_and_dropped_when_the_squeeze_lets_go() {
        let mut sim = sim();
        let mut b = BoxContact::new(2.0, 3000.0, 0.6).unwrap_or_else(|e| panic!("{e}"));
        b.set_width(0.4);
        let across = Vector3::y();
        let apart = |s: f64| [Vector3::new(0.5, 0.5 * s, 1.0), Vector3::new(0.5, -0.5 * s, 1.0)];
        // Not touching: no force, nothing grasped.
        let f = b.step(&mut sim, apart(0.45), &across, true, 0.002).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((f, b.held()), (0.0, false));
        // 0.01 m in: 30 N, 2 * 0.6 * 30 = 36 N >= 2 kg * 9.81, but not yet allowed.
        let f = b.step(&mut sim, apart(0.39), &across, false, 0.002).unwrap_or_else(|e| panic!("{e}"));
        assert!((f - 30.0).abs() < 1e-9 && !b.held());
        b.step(&mut sim, apart(0.39), &across, true, 0.002).unwrap_or_else(|e| panic!("{e}"));
        assert!(b.held());
        assert!((sim.payload_mass() - 2.0).abs() < 1e-12);
        // 0.005 m in: 15 N carries 18 N < 19.62 N: dropped.
        b.step(&mut sim, apart(0.395), &across, true, 0.002).unwrap_or_else(|e| panic!("{e}"));
        assert!(!b.held());
        assert_eq!(sim.payload_mass(), 0.0);
        assert!((b.squeeze_max() - 30.0).abs() < 1e-9);
        assert!(b.squeeze_min_lifted().is_some_and(|f| (f - 15.0).abs() < 1e-9));
    }

    #[test]
    fn a_free_object_on_a_still_palm_stays_and_a_shaken_one_slides() {
        let sim = sim();
        let up = UnitQuaternion::identity();
        let mut o = FreeObject::new(&sim, 0.5, 0.035, 0.09, &up).unwrap_or_else(|e| panic!("{e}"));
        for _ in 0..10 {
            o.step(&up, &Vector3::zeros(), 0.002);
        }
        assert_eq!((o.force_ratio_max(), o.tilt_max()), (0.0, 0.0));
        assert!(o.stayed());
        assert!((o.force_ratio_limit() - 0.035 / 0.09).abs() < 1e-15);
        // A sideways jolt of 1 m/s in one tick, far beyond the friction cone.
        o.step(&up, &Vector3::new(1.0, 0.0, 0.0), 0.002);
        assert!(!o.stayed());
    }

    #[test]
    fn props_refuse_unphysical_parameters() {
        let sim = sim();
        let up = UnitQuaternion::identity();
        assert!(matches!(BoxContact::new(-1.0, 3000.0, 0.6), Err(SimError::InvalidConfig { field: "box mass", .. })));
        assert!(matches!(BoxContact::new(1.0, 0.0, 0.6), Err(SimError::InvalidConfig { .. })));
        assert!(matches!(BoxContact::new(1.0, 3000.0, f64::NAN), Err(SimError::InvalidConfig { .. })));
        assert!(matches!(
            FreeObject::new(&sim, 0.5, 0.0, 0.09, &up),
            Err(SimError::InvalidConfig { field: "object base radius", .. })
        ));
    }
}
