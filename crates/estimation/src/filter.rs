//! Signal filters for the control path: first- and second-order low-pass filters discretised
//! exactly (zero-order hold), joint velocity from encoder differences (Fig. 4.15: "the
//! derivatives are obtained by numerical differentiation"), and a fixed-length moving average
//! (4.4.3: "a simple moving average filter" on the wrench).
//!
//! Every filter here is a fixed-size value: construction validates the configuration and
//! precomputes the discrete coefficients; `step` is arithmetic only. A non-finite input sample
//! is skipped (the state holds) and counted, so one NaN from a sensor cannot poison the state.

use nalgebra::{Matrix3, SVector};

use crate::error::{positive, EstimationError};

/// Discrete pole of a first-order low-pass with time constant `tau` sampled at `dt`, exact
/// under a zero-order hold: `a = exp(-dt / tau)`.
pub fn first_order_pole(tau: f64, dt: f64) -> f64 {
    (-dt / tau).exp()
}

/// Time constant of a first-order low-pass with cutoff `cutoff_hz`: `tau = 1 / (2 pi f_c)`.
pub fn time_constant(cutoff_hz: f64) -> f64 {
    1.0 / (2.0 * std::f64::consts::PI * cutoff_hz)
}

/// How [`LowPass1`] samples `tau y' + y = u`.
#[derive(Clone, Copy, Debug, PartialEq)]
enum FirstOrderForm {
    /// Exact under a zero-order hold: `y_k = a y_{k-1} + (1 - a) u_k`, `a = exp(-dt / tau)`.
    Exact,
    /// Backward Euler: `y_k = y_{k-1} + k (u_k - y_{k-1})`, `k = dt / (tau + dt)`.
    BackwardEuler,
}

/// First-order low-pass `tau y' + y = u` with unity DC gain, exact for a piecewise-constant
/// input (`y_k = a y_{k-1} + (1 - a) u_k`, `a = exp(-dt / tau)`) or by backward Euler
/// ([`LowPass1::backward_euler`]). The first sample initialises the output (no start-up
/// transient) unless the output was set by [`LowPass1::reset_to`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowPass1<const N: usize> {
    form: FirstOrderForm,
    /// The pole `a` (exact) or the gain `k` (backward Euler).
    a: f64,
    y: SVector<f64, N>,
    primed: bool,
    rejected: u64,
}

impl<const N: usize> LowPass1<N> {
    /// A filter with cutoff `cutoff_hz` (Hz) at sample period `dt` (s).
    pub fn new(cutoff_hz: f64, dt: f64) -> Result<Self, EstimationError> {
        let fc = positive("cutoff_hz", cutoff_hz)?;
        Self::from_time_constant(time_constant(fc), dt)
    }

    /// A filter with time constant `tau` (s) at sample period `dt` (s).
    pub fn from_time_constant(tau: f64, dt: f64) -> Result<Self, EstimationError> {
        let tau = positive("time_constant", tau)?;
        let dt = positive("dt", dt)?;
        Ok(LowPass1 {
            form: FirstOrderForm::Exact,
            a: first_order_pole(tau, dt),
            y: SVector::zeros(),
            primed: false,
            rejected: 0,
        })
    }

    /// The backward-Euler filter of time constant `tau` (s) at `dt` (s): `y += k (u - y)`,
    /// `k = dt / (tau + dt)`, pole `tau / (tau + dt)`, a little slower than the exact
    /// `exp(-dt / tau)`.
    pub fn backward_euler(tau: f64, dt: f64) -> Result<Self, EstimationError> {
        let tau = positive("time_constant", tau)?;
        let dt = positive("dt", dt)?;
        Ok(LowPass1 {
            form: FirstOrderForm::BackwardEuler,
            a: dt / (tau + dt),
            y: SVector::zeros(),
            primed: false,
            rejected: 0,
        })
    }

    /// Discrete pole (0: no filtering, close to 1: heavy filtering).
    pub fn pole(&self) -> f64 {
        match self.form {
            FirstOrderForm::Exact => self.a,
            FirstOrderForm::BackwardEuler => 1.0 - self.a,
        }
    }

    /// Filter one sample; returns the new output.
    pub fn step(&mut self, u: &SVector<f64, N>) -> SVector<f64, N> {
        if !u.iter().all(|x| x.is_finite()) {
            self.rejected += 1;
            return self.y;
        }
        if !self.primed {
            self.y = *u;
            self.primed = true;
            return self.y;
        }
        match self.form {
            FirstOrderForm::Exact => self.y = self.y * self.a + u * (1.0 - self.a),
            FirstOrderForm::BackwardEuler => self.y += (u - self.y) * self.a,
        }
        self.y
    }

    /// Current output.
    pub fn output(&self) -> SVector<f64, N> {
        self.y
    }

    /// Set the output (and mark the filter initialised).
    pub fn reset_to(&mut self, y: SVector<f64, N>) {
        self.y = y;
        self.primed = true;
    }

    /// Forget the state: the next sample initialises the output again.
    pub fn reset(&mut self) {
        self.y = SVector::zeros();
        self.primed = false;
    }

    /// Non-finite samples skipped so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// Second-order low-pass `y'' + 2 zeta w y' + w^2 y = w^2 u` (`w = 2 pi f_c`), discretised
/// exactly for a piecewise-constant input: `x_{k+1} = Phi x_k + Gamma u_k` with
/// `[Phi Gamma; 0 1] = exp([A B; 0 0] dt)`, `x = [y, y']`. Unity DC gain. The first sample
/// initialises the output at rest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowPass2<const N: usize> {
    phi: [[f64; 2]; 2],
    gamma: [f64; 2],
    y: SVector<f64, N>,
    dy: SVector<f64, N>,
    primed: bool,
    rejected: u64,
}

impl<const N: usize> LowPass2<N> {
    /// A filter with natural frequency `cutoff_hz` (Hz) and damping ratio `damping` (1:
    /// critically damped, 0.707: Butterworth) at sample period `dt` (s).
    pub fn new(cutoff_hz: f64, damping: f64, dt: f64) -> Result<Self, EstimationError> {
        let fc = positive("cutoff_hz", cutoff_hz)?;
        let zeta = positive("damping", damping)?;
        let dt = positive("dt", dt)?;
        let w = 2.0 * std::f64::consts::PI * fc;
        // Augmented system [A B; 0 0] dt; its exponential holds Phi and Gamma.
        #[rustfmt::skip]
        let m = Matrix3::new(
            0.0,         1.0,                 0.0,
            -w * w,      -2.0 * zeta * w,     w * w,
            0.0,         0.0,                 0.0,
        ) * dt;
        let e = m.exp();
        let phi = [[e[(0, 0)], e[(0, 1)]], [e[(1, 0)], e[(1, 1)]]];
        let gamma = [e[(0, 2)], e[(1, 2)]];
        if !phi.iter().flatten().chain(gamma.iter()).all(|x| x.is_finite()) {
            return Err(EstimationError::OutOfRange {
                field: "cutoff_hz",
                value: cutoff_hz,
                reason: "the discretisation is not finite",
            });
        }
        Ok(LowPass2 { phi, gamma, y: SVector::zeros(), dy: SVector::zeros(), primed: false, rejected: 0 })
    }

    /// Filter one sample; returns the new output.
    pub fn step(&mut self, u: &SVector<f64, N>) -> SVector<f64, N> {
        if !u.iter().all(|x| x.is_finite()) {
            self.rejected += 1;
            return self.y;
        }
        if !self.primed {
            self.y = *u;
            self.dy = SVector::zeros();
            self.primed = true;
            return self.y;
        }
        let [[p00, p01], [p10, p11]] = self.phi;
        let [g0, g1] = self.gamma;
        let y = self.y * p00 + self.dy * p01 + u * g0;
        let dy = self.y * p10 + self.dy * p11 + u * g1;
        self.y = y;
        self.dy = dy;
        self.y
    }

    /// Current output.
    pub fn output(&self) -> SVector<f64, N> {
        self.y
    }

    /// Forget the state: the next sample initialises the output again.
    pub fn reset(&mut self) {
        self.y = SVector::zeros();
        self.dy = SVector::zeros();
        self.primed = false;
    }

    /// Non-finite samples skipped so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// Order of the low-pass applied to the encoder difference quotient.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VelocityFilterKind {
    /// No filtering: the raw difference quotient.
    None,
    /// First-order low-pass with this cutoff (Hz).
    FirstOrder { cutoff_hz: f64 },
    /// Second-order low-pass with this natural frequency (Hz) and damping ratio.
    SecondOrder { cutoff_hz: f64, damping: f64 },
    /// First-order backward-Euler low-pass of this time constant (s), starting at rest
    /// ([`LowPass1::backward_euler`]).
    BackwardEuler { time_constant: f64 },
}

/// Configuration of [`VelocityEstimator`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityEstimatorConfig {
    /// Sample period of the positions (s).
    pub dt: f64,
    pub filter: VelocityFilterKind,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum VelocityFilter<const N: usize> {
    None,
    First(LowPass1<N>),
    Second(LowPass2<N>),
}

/// Joint velocity from encoder differences (Fig. 4.15): the difference quotient
/// `(q_k - q_{k-1}) / dt` is the exact mean velocity over the last period, and it is passed
/// through a first- or second-order low-pass discretised exactly for that piecewise-constant
/// signal (or by backward Euler). The first sample returns zero velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VelocityEstimator<const N: usize> {
    dt: f64,
    filter: VelocityFilter<N>,
    last: SVector<f64, N>,
    velocity: SVector<f64, N>,
    primed: bool,
    rejected: u64,
}

impl<const N: usize> VelocityEstimator<N> {
    /// Validates `dt` and the cutoff (below Nyquist, `1 / (2 dt)`).
    pub fn new(config: VelocityEstimatorConfig) -> Result<Self, EstimationError> {
        let dt = positive("dt", config.dt)?;
        let filter = match config.filter {
            VelocityFilterKind::None => VelocityFilter::None,
            VelocityFilterKind::FirstOrder { cutoff_hz } => {
                let nyquist = 0.5 / dt;
                if cutoff_hz >= nyquist {
                    return Err(EstimationError::OutOfRange {
                        field: "cutoff_hz",
                        value: cutoff_hz,
                        reason: "must be below the Nyquist frequency 1 / (2 dt)",
                    });
                }
                VelocityFilter::First(LowPass1::new(cutoff_hz, dt)?)
            }
            VelocityFilterKind::SecondOrder { cutoff_hz, damping } => {
                let nyquist = 0.5 / dt;
                if cutoff_hz >= nyquist {
                    return Err(EstimationError::OutOfRange {
                        field: "cutoff_hz",
                        value: cutoff_hz,
                        reason: "must be below the Nyquist frequency 1 / (2 dt)",
                    });
                }
                VelocityFilter::Second(LowPass2::new(cutoff_hz, damping, dt)?)
            }
            VelocityFilterKind::BackwardEuler { time_constant } => {
                let mut f = LowPass1::backward_euler(time_constant, dt)?;
                f.reset_to(SVector::zeros());
                VelocityFilter::First(f)
            }
        };
        Ok(VelocityEstimator {
            dt,
            filter,
            last: SVector::zeros(),
            velocity: SVector::zeros(),
            primed: false,
            rejected: 0,
        })
    }

    /// Feed the encoder positions of this tick; returns the filtered velocity.
    pub fn step(&mut self, position: &SVector<f64, N>) -> SVector<f64, N> {
        if !position.iter().all(|x| x.is_finite()) {
            self.rejected += 1;
            return self.velocity;
        }
        if !self.primed {
            self.last = *position;
            self.primed = true;
            return self.velocity;
        }
        let raw = (position - self.last) / self.dt;
        self.last = *position;
        self.velocity = match &mut self.filter {
            VelocityFilter::None => raw,
            VelocityFilter::First(f) => f.step(&raw),
            VelocityFilter::Second(f) => f.step(&raw),
        };
        self.velocity
    }

    /// Last velocity estimate.
    pub fn velocity(&self) -> SVector<f64, N> {
        self.velocity
    }

    /// Forget the history (e.g. after an encoder fault): the next sample restarts at rest.
    pub fn reset(&mut self) {
        self.primed = false;
        self.velocity = SVector::zeros();
        match &mut self.filter {
            VelocityFilter::None => {}
            VelocityFilter::First(f) if f.form == FirstOrderForm::BackwardEuler => f.reset_to(SVector::zeros()),
            VelocityFilter::First(f) => f.reset(),
            VelocityFilter::Second(f) => f.reset(),
        }
    }

    /// Non-finite position samples skipped so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// Moving average over the last `L` samples of a `D`-vector (4.4.3, for the wrench), in a
/// fixed ring buffer. The running sum is recomputed from the buffer every time the ring wraps,
/// so rounding cannot drift. Until `L` samples have arrived it averages those it has.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MovingAverage<const D: usize, const L: usize> {
    buffer: [SVector<f64, D>; L],
    sum: SVector<f64, D>,
    head: usize,
    count: usize,
    rejected: u64,
}

impl<const D: usize, const L: usize> Default for MovingAverage<D, L> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const D: usize, const L: usize> MovingAverage<D, L> {
    /// An empty filter. `L` must be at least 1 (checked at compile time).
    pub const fn new() -> Self {
        const { assert!(L > 0, "MovingAverage needs a length of at least 1") };
        MovingAverage {
            buffer: [SVector::from_array_storage(nalgebra::ArrayStorage([[0.0; D]; 1])); L],
            sum: SVector::from_array_storage(nalgebra::ArrayStorage([[0.0; D]; 1])),
            head: 0,
            count: 0,
            rejected: 0,
        }
    }

    /// Add a sample; returns the mean of the samples in the window.
    pub fn step(&mut self, x: &SVector<f64, D>) -> SVector<f64, D> {
        if !x.iter().all(|v| v.is_finite()) {
            self.rejected += 1;
            return self.mean();
        }
        if let Some(slot) = self.buffer.get_mut(self.head) {
            if self.count == L {
                self.sum -= *slot;
            } else {
                self.count += 1;
            }
            *slot = *x;
            self.sum += x;
        }
        self.head += 1;
        if self.head >= L {
            self.head = 0;
            // Exact resummation once a cycle keeps the running sum from drifting.
            self.sum = self.buffer.iter().take(self.count).fold(SVector::zeros(), |s, b| s + b);
        }
        self.mean()
    }

    /// Mean of the samples in the window (zero when empty).
    pub fn mean(&self) -> SVector<f64, D> {
        if self.count == 0 {
            SVector::zeros()
        } else {
            self.sum / self.count as f64
        }
    }

    /// Samples in the window.
    pub fn len(&self) -> usize {
        self.count
    }

    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Empty the window.
    pub fn reset(&mut self) {
        self.sum = SVector::zeros();
        self.head = 0;
        self.count = 0;
    }

    /// Non-finite samples skipped so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SVector, Vector1, Vector2};

    #[test]
    fn first_order_step_response_is_exact() {
        let dt = 0.002;
        let tau = 0.05;
        let mut f = LowPass1::<1>::from_time_constant(tau, dt).unwrap();
        f.step(&Vector1::new(0.0));
        let mut y = 0.0;
        for k in 1..=100 {
            y = f.step(&Vector1::new(1.0))[0];
            let exact = 1.0 - (-(k as f64) * dt / tau).exp();
            assert!((y - exact).abs() < 1e-12, "k {k}: {y} vs {exact}");
        }
        assert!(y > 0.98);
    }

    #[test]
    fn backward_euler_step_response_and_start_at_rest() {
        let (dt, tau) = (0.002, 0.02);
        let mut f = LowPass1::<1>::backward_euler(tau, dt).unwrap();
        f.reset_to(Vector1::new(0.0));
        let pole = tau / (tau + dt);
        assert!((f.pole() - pole).abs() < 1e-15);
        let mut inline = 0.0;
        for k in 1..=100 {
            let y = f.step(&Vector1::new(1.0))[0];
            // The step `y += k (u - y)`, bit for bit.
            inline += dt / (tau + dt) * (1.0 - inline);
            assert_eq!(y, inline);
            assert!((y - (1.0 - pole.powi(k))).abs() < 1e-12, "k {k}");
        }
        // A velocity estimator on it starts at rest: the first difference is filtered too.
        let mut v = VelocityEstimator::<1>::new(VelocityEstimatorConfig {
            dt,
            filter: VelocityFilterKind::BackwardEuler { time_constant: tau },
        })
        .unwrap();
        assert_eq!(v.step(&Vector1::new(1.0))[0], 0.0);
        let raw = ((1.0 + dt) - 1.0) / dt;
        assert_eq!(v.step(&Vector1::new(1.0 + dt))[0], raw * (dt / (tau + dt)));
    }

    #[test]
    fn second_order_matches_the_continuous_step_response_and_has_unity_gain() {
        let dt = 0.001;
        let fc = 5.0;
        for zeta in [0.5, 1.0, 2.0] {
            let mut f = LowPass2::<1>::new(fc, zeta, dt).unwrap();
            f.step(&Vector1::new(0.0));
            let w = 2.0 * std::f64::consts::PI * fc;
            for k in 1..=2000 {
                let y = f.step(&Vector1::new(1.0))[0];
                let t = k as f64 * dt;
                // Closed-form unit-step response of w^2 / (s^2 + 2 zeta w s + w^2).
                let exact = if (zeta - 1.0).abs() < 1e-12 {
                    1.0 - (1.0 + w * t) * (-w * t).exp()
                } else if zeta < 1.0 {
                    let wd = w * (1.0 - zeta * zeta).sqrt();
                    1.0 - (-zeta * w * t).exp() * ((wd * t).cos() + zeta * w / wd * (wd * t).sin())
                } else {
                    let s = (zeta * zeta - 1.0).sqrt();
                    let (p1, p2) = (-w * (zeta - s), -w * (zeta + s));
                    1.0 + (p2 * (p1 * t).exp() - p1 * (p2 * t).exp()) / (p1 - p2)
                };
                assert!((y - exact).abs() < 1e-9, "zeta {zeta} k {k}: {y} vs {exact}");
            }
        }
    }

    #[test]
    fn velocity_of_a_ramp_is_exact_and_of_a_sine_has_the_first_order_lag() {
        let dt = 0.004;
        for filter in [
            VelocityFilterKind::None,
            VelocityFilterKind::FirstOrder { cutoff_hz: 20.0 },
            VelocityFilterKind::SecondOrder { cutoff_hz: 20.0, damping: 0.8 },
        ] {
            let mut v = VelocityEstimator::<2>::new(VelocityEstimatorConfig { dt, filter }).unwrap();
            let mut out = Vector2::zeros();
            for k in 0..500 {
                let t = k as f64 * dt;
                out = v.step(&Vector2::new(0.3 * t, -1.2 * t + 0.5));
            }
            assert!((out - Vector2::new(0.3, -1.2)).amax() < 1e-9, "{filter:?}: {out}");
        }
        // A 2 Hz sine through a 20 Hz first-order filter: amplitude 1/sqrt(1 + (2/20)^2),
        // lag atan(0.1) plus half a sample from the difference quotient.
        let mut v = VelocityEstimator::<1>::new(VelocityEstimatorConfig {
            dt,
            filter: VelocityFilterKind::FirstOrder { cutoff_hz: 20.0 },
        })
        .unwrap();
        let w = 2.0 * std::f64::consts::PI * 2.0;
        let mut peak: f64 = 0.0;
        for k in 0..2000 {
            let t = k as f64 * dt;
            let y = v.step(&Vector1::new((w * t).sin()))[0];
            if t > 2.0 {
                peak = peak.max(y.abs());
            }
        }
        let expected = w / (1.0 + 0.01f64).sqrt() * ((w * dt / 2.0).sin() / (w * dt / 2.0));
        assert!((peak - expected).abs() / expected < 0.01, "{peak} vs {expected}");
    }

    #[test]
    fn velocity_rejects_non_finite_samples_and_holds() {
        let mut v = VelocityEstimator::<1>::new(VelocityEstimatorConfig { dt: 0.01, filter: VelocityFilterKind::None })
            .unwrap();
        v.step(&Vector1::new(0.0));
        assert_eq!(v.step(&Vector1::new(0.01))[0], 1.0);
        assert_eq!(v.step(&Vector1::new(f64::NAN))[0], 1.0);
        assert_eq!(v.rejected(), 1);
        assert!((v.step(&Vector1::new(0.02))[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn bad_configs_name_the_field() {
        let e = VelocityEstimator::<1>::new(VelocityEstimatorConfig { dt: 0.0, filter: VelocityFilterKind::None })
            .unwrap_err();
        assert_eq!(e, EstimationError::NotPositive { field: "dt", value: 0.0 });
        let e = VelocityEstimator::<1>::new(VelocityEstimatorConfig {
            dt: 0.004,
            filter: VelocityFilterKind::FirstOrder { cutoff_hz: 200.0 },
        })
        .unwrap_err();
        assert!(matches!(e, EstimationError::OutOfRange { field: "cutoff_hz", .. }));
        assert!(matches!(
            LowPass2::<1>::new(5.0, -1.0, 0.001),
            Err(EstimationError::NotPositive { field: "damping", .. })
        ));
        assert!(matches!(
            LowPass1::<1>::new(f64::NAN, 0.001),
            Err(EstimationError::NotPositive { field: "cutoff_hz", .. })
        ));
    }

    #[test]
    fn moving_average_window_and_resummation() {
        let mut m = MovingAverage::<2, 4>::new();
        assert_eq!(m.mean(), Vector2::zeros());
        assert_eq!(m.step(&Vector2::new(4.0, 0.0)), Vector2::new(4.0, 0.0));
        assert_eq!(m.step(&Vector2::new(0.0, 8.0)), Vector2::new(2.0, 4.0));
        m.step(&Vector2::new(1.0, 1.0));
        m.step(&Vector2::new(3.0, 3.0));
        assert_eq!(m.len(), 4);
        // Window now [4,0],[0,8],[1,1],[3,3]; the next sample drops [4,0].
        let y = m.step(&Vector2::new(8.0, 0.0));
        assert!((y - Vector2::new(3.0, 3.0)).amax() < 1e-15);
        // A long run of large and small values does not drift.
        let mut m = MovingAverage::<1, 7>::new();
        for k in 0..100_000 {
            m.step(&Vector1::new(if k % 2 == 0 { 1e12 } else { 1e-3 }));
        }
        // Within one more cycle of the ring after the big values have left the window, the
        // resummation makes the mean exact again.
        for _ in 0..14 {
            m.step(&Vector1::new(0.25));
        }
        assert_eq!(m.mean()[0], 0.25);
        assert_eq!(m.step(&SVector::<f64, 1>::new(f64::INFINITY))[0], 0.25);
        assert_eq!(m.rejected(), 1);
    }
}
