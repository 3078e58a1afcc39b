//! Closed-form COM lean of the ballbot with its 2-DOF arms (3.2.3): massless arms of length
//! `L_arm` at shoulder height `L_joint`, both arms together in the sagittal plane, the payload
//! at the distal ends, arm angle `alpha` from hanging down (positive forward, toward +x).
//!
//! Corrections (SPEC §5):
//! - eq. 3.10 / 3.11 invert the ratio; the lean is `atan2(horizontal moment, vertical
//!   moment)` as eq. 3.6 has it: `phi_eq = -atan2(m_load L_arm sin(alpha), m_body L_com +
//!   m_load (L_joint - L_arm cos(alpha)))`. Exact for any lean: the lean rotates the
//!   body-frame COM about the ball centre.
//! - eq. 3.12 vs 3.13: the lever arm is relative to gravity. With the body leaned by `phi`
//!   (top toward +x) the arm direction in the world is `(sin(alpha - phi), -cos(alpha -
//!   phi))`, so the shoulder torque of the payload is `tau = L_arm m_load g sin(alpha - phi)`
//!   (3.13's form; 3.12's `sin(alpha)` holds only upright).
//! - eq. 3.16 is then eq. 3.11 with `m_load` from the SEA torque `tau = K_s |delta_alpha|`
//!   (3.14, 3.15); the printed 3.16 moves `sin(alpha - phi)` onto the wrong term. Here:
//!   `phi_eq = -atan2(tau L_arm sin(alpha), g L_arm sin(alpha - phi) m_body L_com +
//!   tau (L_joint - L_arm cos(alpha)))`.

use crate::error::{positive, BalanceError};

/// The planar model of Table 3.1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TwoDofArms {
    /// Body mass without arms and ball (kg).
    pub m_body: f64,
    /// Body COM height above the ball centre (m).
    pub l_com: f64,
    /// Shoulder joint height above the ball centre (m).
    pub l_joint: f64,
    /// Arm length, shoulder to payload (m).
    pub l_arm: f64,
    /// Gravity (m/s^2).
    pub g: f64,
}

impl Default for TwoDofArms {
    /// Table 3.1: 81.65 kg, 0.71 m, 1.3 m, 0.56 m; g = 9.81.
    fn default() -> Self {
        TwoDofArms { m_body: 81.65, l_com: 0.71, l_joint: 1.3, l_arm: 0.56, g: 9.81 }
    }
}

impl TwoDofArms {
    pub fn validate(&self) -> Result<(), BalanceError> {
        positive("m_body", self.m_body)?;
        positive("l_com", self.l_com)?;
        positive("l_joint", self.l_joint)?;
        positive("l_arm", self.l_arm)?;
        positive("g", self.g)?;
        Ok(())
    }

    /// Equilibrium lean for a total payload `m_load` at arm angle `alpha`: eq. 3.11 corrected (rad).
    pub fn equilibrium_lean(&self, m_load: f64, alpha: f64) -> f64 {
        let horizontal = m_load * self.l_arm * alpha.sin();
        let vertical = self.m_body * self.l_com + m_load * (self.l_joint - self.l_arm * alpha.cos());
        -horizontal.atan2(vertical)
    }

    /// Payload mass from the total shoulder torque `tau` at arm angle `alpha` and lean `phi`:
    /// eq. 3.13 with the lever arm relative to gravity (kg). `None` when the arm is within
    /// 1e-6 rad of vertical (no lever arm).
    pub fn payload_from_torque(&self, tau: f64, alpha: f64, phi: f64) -> Option<f64> {
        let s = (alpha - phi).sin();
        if s.abs() < 1e-6 {
            return None;
        }
        Some(tau / (self.l_arm * self.g * s))
    }

    /// Equilibrium lean from the SEA spring (eq. 3.16 corrected): stiffness `k_s` (N m/rad),
    /// deflection magnitude `deflection` (rad, eq. 3.14), arm angle `alpha`, current lean `phi`.
    pub fn equilibrium_lean_sea(&self, k_s: f64, deflection: f64, alpha: f64, phi: f64) -> Option<f64> {
        let tau = k_s * deflection;
        let s = (alpha - phi).sin();
        if s.abs() < 1e-6 {
            return None;
        }
        let horizontal = tau * self.l_arm * alpha.sin();
        let vertical =
            self.g * self.l_arm * s * self.m_body * self.l_com + tau * (self.l_joint - self.l_arm * alpha.cos());
        // Multiplying both moments by g L_arm sin(alpha - phi) keeps atan2's quadrant only if
        // that factor is positive.
        let lean = if s > 0.0 { -horizontal.atan2(vertical) } else { -(-horizontal).atan2(-vertical) };
        Some(lean)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_3_1_fifteen_kg_at_ninety_degrees_leans_back_6_2_degrees() {
        let arms = TwoDofArms::default();
        let lean = arms.equilibrium_lean(15.0, 90f64.to_radians()).to_degrees();
        println!("eq. 3.11 (corrected), 15 kg at alpha = 90 deg: {lean:.3} deg (thesis 3.3.1: 6.2 deg back)");
        assert!((lean + 6.188).abs() < 1e-3, "{lean}");
        assert_eq!(format!("{:.1}", -lean), "6.2");
        // No payload or arms down: no lean.
        assert_eq!(arms.equilibrium_lean(0.0, 1.0), 0.0);
        assert!(arms.equilibrium_lean(10.0, 0.0).abs() < 1e-15);
    }

    #[test]
    fn sea_form_agrees_with_the_mass_form() {
        let arms = TwoDofArms::default();
        let (m, alpha, phi, k_s): (f64, f64, f64, f64) = (12.0, 1.2, -0.09, 300.0);
        // The spring deflects by the gravity torque of the payload about the shoulder.
        let tau = arms.l_arm * m * arms.g * (alpha - phi).sin();
        let est = arms.payload_from_torque(tau, alpha, phi).unwrap_or(f64::NAN);
        assert!((est - m).abs() < 1e-12);
        let sea = arms.equilibrium_lean_sea(k_s, tau / k_s, alpha, phi).unwrap_or(f64::NAN);
        assert!((sea - arms.equilibrium_lean(m, alpha)).abs() < 1e-14, "{sea}");
        assert!(arms.payload_from_torque(1.0, 0.3, 0.3).is_none());
    }
}
