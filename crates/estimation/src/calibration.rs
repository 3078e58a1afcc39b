//! The payload calibration map of eq. 3.17, `m = a tau^2 + b alpha^2 + c tau alpha + d tau +
//! e alpha + f`, its least-squares fit from a recorded calibration run (3.2.3.1: the arms follow
//! a sinusoid while holding several known payloads; Fig. 3.5), and a per-tick estimator built
//! on it.
//!
//! The fit is offline: it allocates (nalgebra `DMatrix` and SVD). The map and the estimator
//! do not.

use nalgebra::{DMatrix, DVector};

use crate::error::{positive, EstimationError};
use crate::mass::MassFilter;

/// Coefficients of eq. 3.17 (`tau` in N m, `alpha` in rad, mass in kg).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuadraticMassModel {
    pub a: f64,
    pub b: f64,
    pub c: f64,
    pub d: f64,
    pub e: f64,
    pub f: f64,
}

impl QuadraticMassModel {
    /// eq. 3.17 as printed in the thesis (3.2.3.1). They map the thesis robot's spring-based
    /// torque reading, in its sign convention (eq. 3.14, `tau = -K_s dalpha`: the fit needs a
    /// negative torque for a positive mass), and its calibration range; they are not
    /// transferable to another robot: refit with [`fit_quadratic`].
    pub const THESIS: QuadraticMassModel =
        QuadraticMassModel { a: -7.357e-05, b: 1.06, c: -0.05059, d: -0.2027, e: 0.906, f: -4.841 };

    /// eq. 3.17: the payload mass for torque `tau` and arm angle `alpha`.
    #[inline]
    pub fn mass(&self, tau: f64, alpha: f64) -> f64 {
        self.a * tau * tau + self.b * alpha * alpha + self.c * tau * alpha + self.d * tau + self.e * alpha + self.f
    }

    /// The coefficients `[a, b, c, d, e, f]`.
    pub fn to_array(&self) -> [f64; 6] {
        [self.a, self.b, self.c, self.d, self.e, self.f]
    }

    /// From the coefficients `[a, b, c, d, e, f]` of eq. 3.17.
    pub fn from_array(k: [f64; 6]) -> QuadraticMassModel {
        QuadraticMassModel { a: k[0], b: k[1], c: k[2], d: k[3], e: k[4], f: k[5] }
    }
}

impl Default for QuadraticMassModel {
    fn default() -> Self {
        QuadraticMassModel::THESIS
    }
}

/// One recorded calibration sample: the joint torque and arm angle with a known payload.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationSample {
    pub torque: f64,
    pub alpha: f64,
    pub mass: f64,
}

/// Quality of a calibration fit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitReport {
    pub samples: usize,
    /// Root-mean-square and largest absolute mass residual over the samples (kg).
    pub rms_residual: f64,
    pub max_residual: f64,
    /// Ratio of the largest to the smallest singular value of the (column-scaled) design.
    pub condition: f64,
}

/// Least-squares fit of eq. 3.17 to calibration samples (SVD of the design matrix, columns
/// scaled to unit magnitude first). Fails when there are fewer than 6 samples, a sample is not
/// finite, or the data cannot determine the six coefficients (e.g. a single arm angle or a
/// single payload: the recording must vary both).
pub fn fit_quadratic(samples: &[CalibrationSample]) -> Result<(QuadraticMassModel, FitReport), EstimationError> {
    let n = samples.len();
    if n < 6 {
        return Err(EstimationError::Fit {
            reason: format!("{n} samples; at least 6 are needed for the 6 coefficients"),
        });
    }
    if let Some((i, s)) =
        samples.iter().enumerate().find(|(_, s)| !(s.torque.is_finite() && s.alpha.is_finite() && s.mass.is_finite()))
    {
        return Err(EstimationError::Fit { reason: format!("sample {i} is not finite: {s:?}") });
    }
    let scale = |f: fn(&CalibrationSample) -> f64| samples.iter().map(|s| f(s).abs()).fold(0.0, f64::max).max(1e-12);
    let st = scale(|s| s.torque);
    let sa = scale(|s| s.alpha);
    let mut design = DMatrix::<f64>::zeros(n, 6);
    let mut rhs = DVector::<f64>::zeros(n);
    for (i, s) in samples.iter().enumerate() {
        let (t, a) = (s.torque / st, s.alpha / sa);
        let row = [t * t, a * a, t * a, t, a, 1.0];
        for (j, v) in row.iter().enumerate() {
            design[(i, j)] = *v;
        }
        rhs[i] = s.mass;
    }
    let svd = design.clone().svd(true, true);
    let smax = svd.singular_values.max();
    let smin = svd.singular_values.min();
    let condition = if smin > 0.0 { smax / smin } else { f64::INFINITY };
    if condition.is_nan() || condition >= 1e10 {
        return Err(EstimationError::Fit {
            reason: format!("the samples do not determine the 6 coefficients (condition {condition:.3e}): vary both the arm angle and the payload"),
        });
    }
    let k = svd.solve(&rhs, 0.0).map_err(|e| EstimationError::Fit { reason: e.to_string() })?;
    let model = QuadraticMassModel {
        a: k[0] / (st * st),
        b: k[1] / (sa * sa),
        c: k[2] / (st * sa),
        d: k[3] / st,
        e: k[4] / sa,
        f: k[5],
    };
    let residuals = &design * &k - &rhs;
    let rms = (residuals.norm_squared() / n as f64).sqrt();
    let max = residuals.amax();
    Ok((model, FitReport { samples: n, rms_residual: rms, max_residual: max, condition }))
}

/// Configuration of [`CalibratedMassEstimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibratedMassConfig {
    /// eq. 3.17 coefficients (default: the thesis's; refit them for another robot).
    pub model: QuadraticMassModel,
    /// Smallest arm angle to gravity `|alpha - phi|` (rad) at which the map is used; below it
    /// the estimate holds (hanging arms carry no information about the payload).
    pub min_angle: f64,
    pub time_constant: f64,
    pub dt: f64,
}

impl Default for CalibratedMassConfig {
    fn default() -> Self {
        CalibratedMassConfig {
            model: QuadraticMassModel::THESIS,
            min_angle: 10f64.to_radians(),
            time_constant: crate::mass::DEFAULT_TIME_CONSTANT,
            dt: 0.002,
        }
    }
}

/// Input of [`CalibratedMassEstimator`], in the variables the map was calibrated in.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CalibratedMassInput {
    /// The calibrated torque reading: in our fits, the sum of the flexion torques of the arms
    /// that share the payload (N m).
    pub torque: f64,
    /// Arm angle relative to the body (rad).
    pub alpha: f64,
    /// Body lean in the arm's plane (rad). The map is evaluated at the arm's angle to gravity,
    /// `alpha - phi` (mass.rs: the lever arm derivation); a calibration recorded on the legs
    /// (phi = 0) then holds while balancing.
    pub phi: f64,
}

/// Per-tick payload estimate from the calibration map (eq. 3.17), low-passed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibratedMassEstimator {
    config: CalibratedMassConfig,
    filter: MassFilter,
}

impl CalibratedMassEstimator {
    /// eq. 3.17 estimator; rejects non-finite coefficients and bad `min_angle`, `time_constant`, `dt`.
    pub fn new(config: CalibratedMassConfig) -> Result<Self, EstimationError> {
        if !config.model.to_array().iter().all(|k| k.is_finite()) {
            return Err(EstimationError::NotFinite { field: "model", value: f64::NAN });
        }
        positive("min_angle", config.min_angle)?;
        Ok(CalibratedMassEstimator { filter: MassFilter::new(config.time_constant, config.dt, 0.0)?, config })
    }

    /// One tick; returns the filtered mass and this tick's raw value (`None`: held).
    pub fn step(&mut self, input: &CalibratedMassInput) -> (f64, Option<f64>) {
        let angle = input.alpha - input.phi;
        let raw = if angle.abs() >= self.config.min_angle && input.torque.is_finite() && angle.is_finite() {
            Some(self.config.model.mass(input.torque, angle))
        } else {
            None
        };
        (self.filter.step(raw), raw)
    }

    /// Set the estimate (kg).
    pub fn reset(&mut self, mass: f64) {
        self.filter.reset(mass);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mass::tests::{loaded, q2};
    use ballbot_model::Data;

    /// splitmix64 and Box-Muller: deterministic noise without a dependency.
    pub(crate) struct Noise(u64);
    impl Noise {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let u1 = self.uniform().max(1e-300);
            let u2 = self.uniform();
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        }
    }

    #[test]
    fn fit_recovers_a_known_quadratic_from_noisy_data() {
        let truth = QuadraticMassModel { a: 2.0e-4, b: 0.8, c: 0.03, d: 0.19, e: -0.7, f: -0.4 };
        let mut noise = Noise(7);
        let mut samples = Vec::new();
        for k in 0..2000 {
            let t = k as f64 * 0.01;
            let alpha = 0.9 + 0.6 * (1.3 * t).sin();
            let torque = 60.0 * noise.uniform();
            samples.push(CalibrationSample { torque, alpha, mass: truth.mass(torque, alpha) + 0.05 * noise.normal() });
        }
        let (fit, report) = fit_quadratic(&samples).unwrap();
        println!("known quadratic + 0.05 kg noise: fit {fit:?}, {report:?}");
        assert!((report.rms_residual - 0.05).abs() < 0.005, "{report:?}");
        // Each coefficient's contribution over the data range (|dk| max|basis|) within a few
        // hundredths of a kilogram (their standard errors are about 0.01 kg); the map itself
        // tightly.
        let range = [60.0f64 * 60.0, 1.5 * 1.5, 60.0 * 1.5, 60.0, 1.5, 1.0];
        for ((x, y), r) in fit.to_array().iter().zip(truth.to_array().iter()).zip(range.iter()) {
            assert!((x - y).abs() * r < 0.05, "{fit:?} vs {truth:?}");
        }
        for s in samples.iter().step_by(97) {
            assert!((fit.mass(s.torque, s.alpha) - truth.mass(s.torque, s.alpha)).abs() < 0.01);
        }
    }

    #[test]
    fn fit_rejects_degenerate_recordings() {
        assert!(matches!(fit_quadratic(&[]), Err(EstimationError::Fit { .. })));
        // One arm angle only: alpha^2, alpha, 1 are collinear.
        let samples: Vec<_> =
            (0..50).map(|k| CalibrationSample { torque: k as f64, alpha: 1.0, mass: 0.1 * k as f64 }).collect();
        assert!(matches!(fit_quadratic(&samples), Err(EstimationError::Fit { .. })));
        let mut samples: Vec<_> =
            (0..50).map(|k| CalibrationSample { torque: k as f64, alpha: 0.01 * k as f64, mass: 1.0 }).collect();
        samples[3].mass = f64::NAN;
        assert!(matches!(fit_quadratic(&samples), Err(EstimationError::Fit { .. })));
    }

    /// A recorded calibration run from the physics: both arms follow a sinusoid between `lo`
    /// and `hi` degrees at 0.2 Hz while holding `mass` split between the hands; the torque
    /// reading is the sum of the two flexion torques from inverse dynamics (RNEA: gravity, the
    /// tubes, payload and tube inertia), plus sensor noise (Table A.1 +-0.6 N m; std 0.1 N m
    /// per sensor, as the simulator), sampled at 250 Hz for 5 s per payload.
    fn physics_run(masses: &[f64], (lo, hi): (f64, f64), noise: &mut Noise) -> Vec<CalibrationSample> {
        let mut samples = Vec::new();
        for &m in masses {
            let model = loaded([m / 2.0, m / 2.0]);
            let mut data = Data::new(&model);
            let (mid, amp, w) =
                ((0.5 * (lo + hi)).to_radians(), (0.5 * (hi - lo)).to_radians(), 2.0 * std::f64::consts::PI * 0.2);
            for k in 0..1250 {
                let t = k as f64 * 0.004;
                let (a, ad, add) = (mid + amp * (w * t).sin(), amp * w * (w * t).cos(), -amp * w * w * (w * t).sin());
                let q = q2([0.0; 2], 0.0, [[a, 0.0], [a, 0.0]]);
                let v = [0.0, 0.0, 0.0, 0.0, 0.0, ad, 0.0, ad, 0.0];
                let acc = [0.0, 0.0, 0.0, 0.0, 0.0, add, 0.0, add, 0.0];
                let tau = model.rnea(&mut data, &q, &v, &acc).unwrap();
                let torque = tau[5] + tau[7] + 0.1 * noise.normal() + 0.1 * noise.normal();
                samples.push(CalibrationSample { torque, alpha: a, mass: m });
            }
        }
        samples
    }

    /// Worst steady-state error of the calibrated estimator for payloads between the
    /// calibration masses, held at `angles` (deg).
    fn validate(fit: QuadraticMassModel, angles: &[f64]) -> f64 {
        let mut est =
            CalibratedMassEstimator::new(CalibratedMassConfig { model: fit, ..CalibratedMassConfig::default() })
                .unwrap();
        let mut worst: f64 = 0.0;
        for &m in &[1.0, 6.0, 11.0, 14.0] {
            let model = loaded([m / 2.0, m / 2.0]);
            let mut data = Data::new(&model);
            for deg in angles {
                let a = deg.to_radians();
                let g = model.generalized_gravity(&mut data, &q2([0.0; 2], 0.0, [[a, 0.0], [a, 0.0]])).unwrap();
                est.reset(0.0);
                let mut out = 0.0;
                for _ in 0..200 {
                    out = est.step(&CalibratedMassInput { torque: g[5] + g[7], alpha: a, phi: 0.0 }).0;
                }
                worst = worst.max((out - m).abs());
            }
        }
        worst
    }

    #[test]
    fn fit_to_a_physics_calibration_run_and_its_residual() {
        // The physics is m = tau / (g L sin(alpha)) - tubes: not a quadratic in (tau, alpha),
        // so the map has a model residual that grows with the calibrated angle range (1 /
        // sin(alpha) is far from linear near hanging). Report it for three ranges.
        let masses = [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0];
        let mut primary = None;
        for (range, check) in [
            ((20.0, 100.0), [30.0, 50.0, 80.0, 95.0]),
            ((40.0, 100.0), [45.0, 60.0, 80.0, 95.0]),
            ((60.0, 100.0), [65.0, 75.0, 85.0, 95.0]),
        ] {
            let mut noise = Noise(42);
            let samples = physics_run(&masses, range, &mut noise);
            let (fit, report) = fit_quadratic(&samples).unwrap();
            let worst = validate(fit, &check);
            println!(
                "physics calibration {:.0}-{:.0} deg, 7 payloads 0-15 kg: rms residual {:.3} kg, max {:.3} kg ({} samples, condition {:.1}); held payloads 1/6/11/14 kg at {check:?} deg: worst error {worst:.3} kg; fit {fit:?}",
                range.0, range.1, report.rms_residual, report.max_residual, report.samples, report.condition
            );
            if range == (60.0, 100.0) {
                primary = Some((report, worst, samples));
            }
        }
        let (report, worst, samples) = primary.unwrap();
        // Calibrated over the band the payload is carried in (60-100 deg: the lift ends at 80
        // deg, the holds are at 90), the map is within the thesis's +-0.5 kg (3.3.2). The
        // quadratic is a local map: calibrate it over the band it will be used in.
        assert!(report.rms_residual < 0.15, "{report:?}");
        assert!(worst < 0.5, "{worst}");
        // The thesis's printed constants on our robot, for the record (their torque is the
        // negated spring reading of another robot: not expected to fit ours).
        let thesis: f64 =
            samples.iter().map(|s| (QuadraticMassModel::THESIS.mass(-s.torque, s.alpha) - s.mass).powi(2)).sum::<f64>()
                / samples.len() as f64;
        println!("thesis constants (torque negated) on the 60-100 deg data: rms error {:.2} kg", thesis.sqrt());
    }

    #[test]
    fn calibrated_estimator_holds_when_hanging_and_validates_its_config() {
        let mut est = CalibratedMassEstimator::new(CalibratedMassConfig::default()).unwrap();
        assert_eq!(est.step(&CalibratedMassInput { torque: -30.0, alpha: 0.05, phi: 0.0 }), (0.0, None));
        let (m, raw) = est.step(&CalibratedMassInput { torque: -30.0, alpha: 1.4, phi: -0.1 });
        let expected = QuadraticMassModel::THESIS.mass(-30.0, 1.5);
        assert!((raw.unwrap() - expected).abs() < 1e-12 && m.abs() < expected.abs());
        let bad = CalibratedMassConfig { min_angle: -1.0, ..CalibratedMassConfig::default() };
        assert!(matches!(
            CalibratedMassEstimator::new(bad),
            Err(EstimationError::NotPositive { field: "min_angle", .. })
        ));
    }
}
