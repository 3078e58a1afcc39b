//! Gain design of the balancing cascade from the linearised planar model (params.rs), the
//! closed-loop poles of the full cascade (continuous, and discrete at the controller rate with
//! the measurement delay and the ball odometry filter), and stability margins.
//!
//! Method (pole placement whose structure maps exactly onto the cascade). With zero
//! references the cascade of 2.3.1 / 3.2.1,
//!
//! ```text
//! phi_d = kp_pos e_p + ki_pos int(e_p) + kd_pos e_v            (eq. 3.4, plus a slow integral)
//! tau   = -(kp_lean e + ki_lean int(e) + kd_lean e_dot),  e = phi_d - phi,  e_dot = -phi_dot
//! ```
//!
//! is a linear state feedback `tau = K x` on `x = [int int p, int p, p, phi, p_dot, phi_dot]`,
//! because the lean integral is itself a state: the flat output `y = p + beta phi` has
//! `y_ddot = k_phi phi`, so `int(phi) = (p_dot + beta phi_dot) / k_phi`. Then
//!
//! ```text
//! K = [ki_l ki_p,  kp_l ki_p + ki_l kp_p,  kp_l kp_p + ki_l kd_p,  kp_l,
//!      kp_l kd_p + ki_l / k_phi,  kd_l + ki_l beta / k_phi]
//! ```
//!
//! and any `K` (here from Ackermann's formula for six chosen poles) gives the cascade gains
//! back: `kp_l = K_3`, `ki_l` a positive root of a quartic, the rest by substitution. The poles
//! are chosen with the cascade's time-scale separation: the lean ("inner") poles near 10 rad/s,
//! about twice the open-loop unstable pole sqrt(a) = 5.4-5.5 rad/s, and the ball ("outer")
//! poles a decade slower near 1 rad/s, below the non-minimum-phase zero of the ball response
//! to lean, sqrt(k_phi / beta) = 2.8 rad/s (the ball first rolls back to lean forward).
//!
//! A naive separated design (inner PID for `phi_ddot = a phi - b tau`, outer PD for
//! `p_ddot = k_phi phi_d`) is unstable on the full model: the torque moves the ball directly
//! (the fast wrong-way response), which the outer velocity gain feeds back positively. The
//! exact mapping avoids that; `tests` check it.

use std::fmt;

use nalgebra::{Complex, DMatrix, Matrix4, Matrix6, Vector6};

use crate::error::{non_negative, positive, BalanceError};
use crate::params::{BallbotParams, PlanarParams};

/// A complex-conjugate pole pair `s^2 + 2 zeta omega s + omega^2` (zeta >= 1: a double real pole at `-omega`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolePair {
    pub omega: f64,
    pub zeta: f64,
}

impl PolePair {
    fn poles(&self) -> [Complex<f64>; 2] {
        if self.zeta >= 1.0 {
            let d = self.omega * (self.zeta * self.zeta - 1.0).sqrt();
            [Complex::new(-self.zeta * self.omega + d, 0.0), Complex::new(-self.zeta * self.omega - d, 0.0)]
        } else {
            let wd = self.omega * (1.0 - self.zeta * self.zeta).sqrt();
            [Complex::new(-self.zeta * self.omega, wd), Complex::new(-self.zeta * self.omega, -wd)]
        }
    }
}

/// What the design places and how the discrete analysis models the loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesignSpec {
    /// Lean-loop complex pole pair (rad/s).
    pub inner: PolePair,
    /// Lean-loop real pole (the lean integral's), rad/s.
    pub inner_real: f64,
    /// Ball-position pole pair (rad/s).
    pub outer: PolePair,
    /// Ball-position integral pole (rad/s); 0 gives the thesis's pure PD outer loop (eq. 3.4).
    pub outer_integral: f64,
    /// Yaw PID: triple pole at `-yaw_omega` (rad/s).
    pub yaw_omega: f64,
    /// Controller period (s): 500 Hz (2.3.2).
    pub dt: f64,
    /// Measurement delay in controller ticks for the discrete analysis.
    pub delay_ticks: usize,
    /// Time constant of the ball odometry's velocity filter (s), see `ballbot_estimation::odometry`.
    pub velocity_filter_tau: f64,
}

impl Default for DesignSpec {
    fn default() -> Self {
        DesignSpec {
            inner: PolePair { omega: 10.0, zeta: 0.7 },
            inner_real: 5.0,
            outer: PolePair { omega: 1.0, zeta: 0.8 },
            outer_integral: 0.3,
            yaw_omega: 4.0,
            dt: 0.002,
            delay_ticks: 1,
            velocity_filter_tau: 0.05,
        }
    }
}

impl DesignSpec {
    /// Reject non-physical specifications.
    pub fn validate(&self) -> Result<(), BalanceError> {
        positive("inner.omega", self.inner.omega)?;
        positive("inner.zeta", self.inner.zeta)?;
        positive("inner_real", self.inner_real)?;
        positive("outer.omega", self.outer.omega)?;
        positive("outer.zeta", self.outer.zeta)?;
        non_negative("outer_integral", self.outer_integral)?;
        positive("yaw_omega", self.yaw_omega)?;
        positive("dt", self.dt)?;
        positive("velocity_filter_tau", self.velocity_filter_tau)?;
        if self.delay_ticks > 50 {
            return Err(BalanceError::InvalidConfig {
                field: "delay_ticks",
                value: self.delay_ticks as f64,
                reason: "at most 50",
            });
        }
        Ok(())
    }

    /// The six closed-loop poles the plane design places.
    pub fn target_poles(&self) -> [Complex<f64>; 6] {
        let i = self.inner.poles();
        let o = self.outer.poles();
        [i[0], i[1], Complex::new(-self.inner_real, 0.0), o[0], o[1], Complex::new(-self.outer_integral, 0.0)]
    }
}

/// Gains of one plane's cascade.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneGains {
    /// Outer loop: lean command per ball position error (rad/m), eq. 3.4 K_p.
    pub kp_pos: f64,
    /// Outer loop: lean command per integrated position error (rad/(m s)).
    pub ki_pos: f64,
    /// Outer loop: lean command per ball velocity error (rad s/m), eq. 3.4 K_d.
    pub kd_pos: f64,
    /// Inner loop: drive torque per lean error (N m/rad).
    pub kp_lean: f64,
    /// Inner loop: drive torque per integrated lean error (N m/(rad s)).
    pub ki_lean: f64,
    /// Inner loop: drive torque per lean-rate error (N m s/rad).
    pub kd_lean: f64,
}

impl PlaneGains {
    /// Reject negative or non-finite gains.
    pub fn validate(&self) -> Result<(), BalanceError> {
        non_negative("kp_pos", self.kp_pos)?;
        non_negative("ki_pos", self.ki_pos)?;
        non_negative("kd_pos", self.kd_pos)?;
        non_negative("kp_lean", self.kp_lean)?;
        non_negative("ki_lean", self.ki_lean)?;
        non_negative("kd_lean", self.kd_lean)?;
        Ok(())
    }
}

/// Gains of the yaw PID.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawGains {
    /// N m/rad.
    pub kp: f64,
    /// N m/(rad s).
    pub ki: f64,
    /// N m s/rad.
    pub kd: f64,
}

/// Six-state open loop `x = [int int p, int p, p, phi, p_dot, phi_dot]` of one plane.
fn augmented(p: &PlanarParams) -> (Matrix6<f64>, Vector6<f64>) {
    let (c_phi, c_tau) = p.ball_accel_coefficients();
    let mut a = Matrix6::zeros();
    a[(0, 1)] = 1.0;
    a[(1, 2)] = 1.0;
    a[(2, 4)] = 1.0;
    a[(3, 5)] = 1.0;
    a[(4, 3)] = c_phi;
    a[(5, 3)] = p.lean_stiffness();
    let mut b = Vector6::zeros();
    b[4] = c_tau;
    b[5] = -p.lean_input_gain();
    (a, b)
}

/// The full-state gain `K` (`tau = K x`) that the cascade gains realise on the linear model.
pub fn full_state_gain(p: &PlanarParams, g: &PlaneGains) -> Vector6<f64> {
    let k_phi = p.accel_per_lean();
    let beta = p.flat_offset();
    Vector6::new(
        g.ki_lean * g.ki_pos,
        g.kp_lean * g.ki_pos + g.ki_lean * g.kp_pos,
        g.kp_lean * g.kp_pos + g.ki_lean * g.kd_pos,
        g.kp_lean,
        g.kp_lean * g.kd_pos + g.ki_lean / k_phi,
        g.kd_lean + g.ki_lean * beta / k_phi,
    )
}

/// Coefficients of the monic polynomial with the given roots (complex pairs give real coefficients).
fn poly_from_roots(roots: &[Complex<f64>; 6]) -> [f64; 7] {
    let mut c = [Complex::new(0.0, 0.0); 7];
    c[0] = Complex::new(1.0, 0.0);
    for (n, r) in roots.iter().enumerate() {
        for k in (1..=n + 1).rev() {
            c[k] -= c[k - 1] * r;
        }
    }
    c.map(|z| z.re)
}

/// Ackermann's formula: `K` with `eig(A + B K)` = `poles` (sign convention `tau = K x`).
fn ackermann(a: &Matrix6<f64>, b: &Vector6<f64>, poles: &[Complex<f64>; 6]) -> Result<Vector6<f64>, BalanceError> {
    let mut ctrb = Matrix6::zeros();
    let mut col = *b;
    for k in 0..6 {
        ctrb.set_column(k, &col);
        col = a * col;
    }
    let inv = ctrb.try_inverse().ok_or(BalanceError::Design { reason: "the plane model is not controllable" })?;
    let c = poly_from_roots(poles);
    // phi(A) = A^6 + c1 A^5 + ... + c6 I, by Horner.
    let mut phi = Matrix6::identity();
    for ck in c.iter().skip(1) {
        phi = phi * a + Matrix6::identity() * *ck;
    }
    let last = inv.row(5).into_owned();
    Ok(-(last * phi).transpose())
}

/// Real positive roots of `x^4 + c3 x^3 + c2 x^2 + c1 x + c0` (companion matrix, Newton-polished).
fn quartic_positive_roots(c3: f64, c2: f64, c1: f64, c0: f64) -> ([f64; 4], usize) {
    let comp = Matrix4::new(-c3, -c2, -c1, -c0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0);
    let ev = comp.complex_eigenvalues();
    let mut out = [0.0; 4];
    let mut n = 0;
    for z in ev.iter() {
        if z.im.abs() > 1e-6 * z.norm().max(1.0) || z.re <= 0.0 {
            continue;
        }
        let mut x = z.re;
        for _ in 0..50 {
            let f = (((x + c3) * x + c2) * x + c1) * x + c0;
            let df = ((4.0 * x + 3.0 * c3) * x + 2.0 * c2) * x + c1;
            if df == 0.0 {
                break;
            }
            let step = f / df;
            x -= step;
            if step.abs() <= 1e-15 * x.abs() {
                break;
            }
        }
        if x > 0.0 && x.is_finite() {
            out[n] = x;
            n += 1;
        }
    }
    (out, n)
}

/// Cascade gains realising the full-state gain `k` (the inverse of `full_state_gain`); of
/// the admissible realisations (all gains non-negative) the one with the smallest lean
/// integral gain, whose lean loop alone is non-oscillatory.
pub fn cascade_from_full_state(p: &PlanarParams, k: &Vector6<f64>) -> Result<PlaneGains, BalanceError> {
    let k_phi = p.accel_per_lean();
    let beta = p.flat_offset();
    let kp_l = k[3];
    if kp_l.is_nan() || kp_l <= 0.0 {
        return Err(BalanceError::Design { reason: "the placed poles need a negative lean gain" });
    }
    // -x^4 / k_phi + K4 x^3 - K2 kp_l x^2 + kp_l^2 K1 x - kp_l^3 K0 = 0 in x = ki_lean.
    let (roots, n) = quartic_positive_roots(
        -k_phi * k[4],
        k_phi * k[2] * kp_l,
        -k_phi * kp_l * kp_l * k[1],
        k_phi * kp_l.powi(3) * k[0],
    );
    let mut best: Option<PlaneGains> = None;
    for &ki_l in roots.iter().take(n) {
        let kd_p = (k[4] - ki_l / k_phi) / kp_l;
        let ki_p = k[0] / ki_l;
        let kp_p = (k[1] - kp_l * ki_p) / ki_l;
        let kd_l = k[5] - ki_l * beta / k_phi;
        let g = PlaneGains { kp_pos: kp_p, ki_pos: ki_p, kd_pos: kd_p, kp_lean: kp_l, ki_lean: ki_l, kd_lean: kd_l };
        let tol = 1e-9;
        if kd_p < -tol || ki_p < -tol || kp_p < -tol || kd_l < -tol {
            continue;
        }
        if best.is_none_or(|b| ki_l < b.ki_lean) {
            best = Some(PlaneGains { ki_pos: ki_p.max(0.0), ..g });
        }
    }
    best.ok_or(BalanceError::Design {
        reason: "no cascade with non-negative gains realises these poles; move the poles",
    })
}

/// Design one plane: place `spec.target_poles()` on the linear model and map onto the cascade.
pub fn design_plane(p: &PlanarParams, spec: &DesignSpec) -> Result<PlaneGains, BalanceError> {
    spec.validate()?;
    let (a, b) = augmented(p);
    let k = ackermann(&a, &b, &spec.target_poles())?;
    let g = cascade_from_full_state(p, &k)?;
    // The realisation must reproduce K (it fails only for a root polished to the wrong value).
    let back = full_state_gain(p, &g);
    if (back - k).amax() > 1e-6 * k.amax().max(1.0) {
        return Err(BalanceError::Design { reason: "the cascade realisation does not reproduce the placed gain" });
    }
    Ok(g)
}

/// Yaw PID for `J psi_ddot = tau`: `J (s + w)^3 = J s^3 + kd s^2 + kp s + ki`.
pub fn design_yaw(yaw_inertia: f64, omega: f64) -> Result<YawGains, BalanceError> {
    positive("yaw inertia", yaw_inertia)?;
    positive("yaw_omega", omega)?;
    Ok(YawGains {
        kp: 3.0 * yaw_inertia * omega * omega,
        ki: yaw_inertia * omega.powi(3),
        kd: 3.0 * yaw_inertia * omega,
    })
}

/// Gain `K_p` of eq. 4.20, `theta_dot_d = K_p phi_dot_G`: the ball angular velocity that lets
/// the COM lean stay zero while the arms shift the COM at rate `phi_dot_G` (rad/s of ball
/// angle per rad/s). In the COM-aligned coordinates `psi = phi - phi_m` the ball equation
/// keeps no arm term (linear momentum) and the lean equation gets the torque
/// `-d/dt sigma`, `sigma = m_a d_dot (h_a - m22 / (m_B l))` for mass `m_a` moving at height
/// `h_a`; keeping `psi = 0` needs `(r m11 + m12) p_ddot = -sigma_dot`, i.e. the ball velocity
/// `p_dot = (m22 - m_B l h_a) / (r m11 + m12) phi_dot_G` with `phi_G = -phi_m`.
pub fn lean_rate_gain(p: &PlanarParams, moving_mass_height: f64) -> f64 {
    (p.m22() - p.m_body * p.l * moving_mass_height) / (p.r * (p.r * p.m11() + p.m12()))
}

/// Eigenvalues of the continuous closed loop `A + B K` of one plane (six states).
pub fn continuous_poles(p: &PlanarParams, g: &PlaneGains) -> [Complex<f64>; 6] {
    let (a, b) = augmented(p);
    let k = full_state_gain(p, g);
    let cl = a + b * k.transpose();
    let ev = cl.complex_eigenvalues();
    let mut out = [Complex::new(0.0, 0.0); 6];
    for (o, e) in out.iter_mut().zip(ev.iter()) {
        *o = *e;
    }
    sort_poles(&mut out);
    out
}

fn sort_poles(p: &mut [Complex<f64>]) {
    p.sort_by(|a, b| b.re.total_cmp(&a.re).then(b.im.total_cmp(&a.im)));
}

/// ZOH discretisation of `[p, phi, p_dot, phi_dot]` over `dt`.
fn zoh(p: &PlanarParams, dt: f64) -> (Matrix4<f64>, nalgebra::Vector4<f64>) {
    let (a, b) = p.state_space();
    let mut m = nalgebra::Matrix5::zeros();
    m.fixed_view_mut::<4, 4>(0, 0).copy_from(&(a * dt));
    m.fixed_view_mut::<4, 1>(0, 4).copy_from(&(b * dt));
    let e = m.exp();
    (e.fixed_view::<4, 4>(0, 0).into_owned(), e.fixed_view::<4, 1>(0, 4).into_owned())
}

/// Closed-loop transition matrix of the discrete cascade exactly as `BalanceController` and
/// `BallOdometry` implement it, on the ZOH plant at `spec.dt`, with `delay` ticks of
/// measurement delay and the drive torque scaled by `gain`. States: plant (4), position
/// integral, lean integral, odometry flat-velocity estimate, delay line (4 per tick).
pub fn discrete_closed_loop(
    p: &PlanarParams,
    g: &PlaneGains,
    spec: &DesignSpec,
    delay: usize,
    gain: f64,
) -> DMatrix<f64> {
    let t = spec.dt;
    let (ad, bd) = zoh(p, t);
    let k_phi = p.accel_per_lean();
    let beta = p.flat_offset();
    let alpha = t / (spec.velocity_filter_tau + t);
    let (ip, ii, iv, base) = (4, 5, 6, 7);
    let n = base + 4 * delay;
    let mut f = DMatrix::zeros(n, n);
    // Measurement rows: x delayed by `delay` ticks.
    let meas = |k: usize| -> usize {
        if delay == 0 {
            k
        } else {
            base + 4 * (delay - 1) + k
        }
    };
    // Odometry (`ballbot_estimation::odometry`), state the predicted flat velocity y_hat: corrected
    // y_plus = y_hat + alpha (p_dot_m + beta phi_dot_m - y_hat), output v = y_plus - beta
    // phi_dot_m, predicted y_hat' = y_plus + dt k_phi phi_m.
    let mut v = vec![0.0; n];
    v[iv] = 1.0 - alpha;
    v[meas(2)] += alpha;
    v[meas(3)] += alpha * beta - beta;
    // Position error e_p = -p; the integral is updated first (backward Euler), then used.
    // phi_d = kp_pos e_p + ki_pos (P + dt e_p) - kd_pos v.
    let mut phi_d = vec![0.0; n];
    phi_d[meas(0)] -= g.kp_pos + g.ki_pos * t;
    phi_d[ip] += g.ki_pos;
    for (pd, vk) in phi_d.iter_mut().zip(v.iter()) {
        *pd -= g.kd_pos * vk;
    }
    // e = phi_d - phi; tau = -(kp e + ki (I + dt e) - kd phi_dot).
    let mut e = phi_d.clone();
    e[meas(1)] -= 1.0;
    let mut tau = vec![0.0; n];
    for (tk, ek) in tau.iter_mut().zip(e.iter()) {
        *tk = -(g.kp_lean + g.ki_lean * t) * ek;
    }
    tau[ii] -= g.ki_lean;
    tau[meas(3)] += g.kd_lean;
    for tk in tau.iter_mut() {
        *tk *= gain;
    }
    for r in 0..4 {
        for c in 0..4 {
            f[(r, c)] += ad[(r, c)];
        }
        for c in 0..n {
            f[(r, c)] += bd[r] * tau[c];
        }
    }
    f[(ip, ip)] += 1.0;
    f[(ip, meas(0))] -= t;
    for c in 0..n {
        f[(ii, c)] += t * e[c];
    }
    f[(ii, ii)] += 1.0;
    f[(iv, iv)] += 1.0 - alpha;
    f[(iv, meas(1))] += t * k_phi;
    f[(iv, meas(2))] += alpha;
    f[(iv, meas(3))] += alpha * beta;
    for d in 0..delay {
        for k in 0..4 {
            let row = base + 4 * d + k;
            let col = if d == 0 { k } else { base + 4 * (d - 1) + k };
            f[(row, col)] = 1.0;
        }
    }
    f
}

/// Spectral radius of the discrete closed loop.
pub fn spectral_radius(f: &DMatrix<f64>) -> f64 {
    f.complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
}

/// Stability margins of one plane's discrete loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Margins {
    /// Stable for drive-torque scalings in `[gain_low, gain_high]` (the plant is open-loop
    /// unstable, so there is a lower bound too).
    pub gain_low: f64,
    pub gain_high: f64,
    /// Largest total measurement delay (controller ticks) that stays stable.
    pub delay_ticks: usize,
}

/// Gain and delay margins, by bisection on the spectral radius of the discrete loop.
pub fn margins(p: &PlanarParams, g: &PlaneGains, spec: &DesignSpec) -> Margins {
    let stable = |gain: f64, d: usize| spectral_radius(&discrete_closed_loop(p, g, spec, d, gain)) < 1.0;
    let d0 = spec.delay_ticks;
    let bisect = |mut inside: f64, mut outside: f64| {
        for _ in 0..40 {
            let mid = (inside * outside).sqrt();
            if stable(mid, d0) {
                inside = mid;
            } else {
                outside = mid;
            }
        }
        inside
    };
    let (gain_low, gain_high) = if stable(1.0, d0) {
        let lo = if stable(1e-3, d0) { 1e-3 } else { bisect(1.0, 1e-3) };
        let hi = if stable(1e3, d0) { 1e3 } else { bisect(1.0, 1e3) };
        (lo, hi)
    } else {
        (f64::NAN, f64::NAN)
    };
    let mut delay_ticks = 0;
    for d in 0..=50 {
        if stable(1.0, d) {
            delay_ticks = d;
        } else {
            break;
        }
    }
    Margins { gain_low, gain_high, delay_ticks }
}

/// Discrete closed-loop poles as equivalent continuous poles `ln(z) / dt`, slowest first,
/// and the spectral radius.
pub fn discrete_poles(p: &PlanarParams, g: &PlaneGains, spec: &DesignSpec) -> (Vec<Complex<f64>>, f64) {
    let f = discrete_closed_loop(p, g, spec, spec.delay_ticks, 1.0);
    let ev = f.complex_eigenvalues();
    let rho = ev.iter().map(|z| z.norm()).fold(0.0, f64::max);
    // Delay-line states at the origin (z = 0) have no continuous equivalent.
    let mut s: Vec<Complex<f64>> = ev.iter().filter(|z| z.norm() > 1e-9).map(|z| z.ln() / spec.dt).collect();
    sort_poles(&mut s);
    (s, rho)
}

/// Everything `ballbot gains` prints: parameters, gains, poles and margins of both planes and yaw.
#[derive(Clone, Debug)]
pub struct BalanceDesign {
    pub params: BallbotParams,
    pub spec: DesignSpec,
    pub gains: [PlaneGains; 2],
    pub yaw: YawGains,
    /// `K_p` of eq. 4.20 per plane.
    pub lean_rate_gain: [f64; 2],
    pub continuous_poles: [[Complex<f64>; 6]; 2],
    pub discrete_poles: [Vec<Complex<f64>>; 2],
    pub spectral_radius: [f64; 2],
    pub margins: [Margins; 2],
}

impl BalanceDesign {
    /// Design both planes and yaw for `params`.
    pub fn new(params: &BallbotParams, spec: &DesignSpec) -> Result<BalanceDesign, BalanceError> {
        spec.validate()?;
        let gx = design_plane(&params.x, spec)?;
        let gy = design_plane(&params.y, spec)?;
        let yaw = design_yaw(params.yaw_inertia, spec.yaw_omega)?;
        let (dx, rx) = discrete_poles(&params.x, &gx, spec);
        let (dy, ry) = discrete_poles(&params.y, &gy, spec);
        Ok(BalanceDesign {
            params: *params,
            spec: *spec,
            gains: [gx, gy],
            yaw,
            lean_rate_gain: [
                lean_rate_gain(&params.x, params.arm_com_height),
                lean_rate_gain(&params.y, params.arm_com_height),
            ],
            continuous_poles: [continuous_poles(&params.x, &gx), continuous_poles(&params.y, &gy)],
            discrete_poles: [dx, dy],
            spectral_radius: [rx, ry],
            margins: [margins(&params.x, &gx, spec), margins(&params.y, &gy, spec)],
        })
    }

    /// Whether every closed loop (continuous and discrete, both planes) is stable.
    pub fn is_stable(&self) -> bool {
        self.continuous_poles.iter().flatten().all(|z| z.re < 0.0) && self.spectral_radius.iter().all(|&r| r < 1.0)
    }
}

fn fmt_pole(z: &Complex<f64>) -> String {
    if z.im.abs() < 1e-9 {
        format!("{:.3}", z.re)
    } else {
        format!("{:.3}{:+.3}i", z.re, z.im)
    }
}

fn fmt_poles(p: &[Complex<f64>]) -> String {
    p.iter().map(fmt_pole).collect::<Vec<_>>().join(", ")
}

impl fmt::Display for BalanceDesign {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.spec;
        writeln!(f, "Balancing controller gains (designed on the linearised planar model, DERIVATION.md §7)")?;
        writeln!(
            f,
            "targets: lean poles w={:.2} rad/s zeta={:.2} and {:.2}; ball poles w={:.2} zeta={:.2} and {:.2} (integral); yaw triple pole {:.2}; controller {:.0} Hz, {} tick measurement delay, odometry filter {:.3} s",
            s.inner.omega, s.inner.zeta, s.inner_real, s.outer.omega, s.outer.zeta, s.outer_integral, s.yaw_omega, 1.0 / s.dt, s.delay_ticks, s.velocity_filter_tau
        )?;
        writeln!(
            f,
            "COM-aligned configuration: equilibrium lean x {:.3} deg, y {:.3} deg; arms' COM height {:.3} m",
            self.params.equilibrium_lean[0].to_degrees(),
            self.params.equilibrium_lean[1].to_degrees(),
            self.params.arm_com_height
        )?;
        for (k, name) in ["x (lean x, about y)", "y (lean y, about -x)"].iter().enumerate() {
            let p = self.params.plane(k);
            let g = &self.gains[k];
            let m = &self.margins[k];
            writeln!(f, "plane {name}:")?;
            writeln!(
                f,
                "  model: m_ball {:.4} kg, I_ball {:.5} kg m^2, r {:.3} m, m_B {:.3} kg, l {:.4} m, I_B {:.4} kg m^2",
                p.m_ball, p.i_ball, p.r, p.m_body, p.l, p.i_body
            )?;
            writeln!(
                f,
                "  open loop: unstable pole {:.4} 1/s, b {:.5} rad/s^2/(N m), k_phi {:.4} m/s^2/rad, beta {:.4} m, ball/lean zero +-{:.3} rad/s",
                p.unstable_pole(),
                p.lean_input_gain(),
                p.accel_per_lean(),
                p.flat_offset(),
                (p.accel_per_lean() / p.flat_offset()).sqrt()
            )?;
            writeln!(
                f,
                "  outer PD(+I) (eq. 3.4): kp {:.4} rad/m, ki {:.4} rad/(m s), kd {:.4} rad s/m",
                g.kp_pos, g.ki_pos, g.kd_pos
            )?;
            writeln!(
                f,
                "  inner PID: kp {:.2} N m/rad, ki {:.2} N m/(rad s), kd {:.2} N m s/rad; eq. 4.20 K_p {:.4}",
                g.kp_lean, g.ki_lean, g.kd_lean, self.lean_rate_gain[k]
            )?;
            writeln!(f, "  continuous closed-loop poles: {}", fmt_poles(&self.continuous_poles[k]))?;
            writeln!(
                f,
                "  discrete ({:.0} Hz, delay {}, odometry) as ln(z)/T: {}  (max |z| {:.6})",
                1.0 / s.dt,
                s.delay_ticks,
                fmt_poles(&self.discrete_poles[k]),
                self.spectral_radius[k]
            )?;
            writeln!(
                f,
                "  margins: stable for drive-torque gain x{:.3} .. x{:.3}; up to {} ticks ({:.0} ms) of measurement delay",
                m.gain_low,
                m.gain_high,
                m.delay_ticks,
                m.delay_ticks as f64 * s.dt * 1e3
            )?;
        }
        let y = &self.yaw;
        writeln!(
            f,
            "yaw PID: J {:.4} kg m^2; kp {:.3} N m/rad, ki {:.3} N m/(rad s), kd {:.3} N m s/rad; poles {:.2} (triple)",
            self.params.yaw_inertia, y.kp, y.ki, y.kd, -s.yaw_omega
        )?;
        write!(f, "stable: {}", self.is_stable())
    }
}

/// The design report of `model` at configuration `q` (arm joints and yaw; ball and lean ignored).
pub fn report(model: &ballbot_model::Model, q: &[f64], spec: &DesignSpec) -> Result<String, BalanceError> {
    let params = BallbotParams::from_model(model, q)?;
    Ok(BalanceDesign::new(&params, spec)?.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ballbot_model::ballbot::Variant;
    use ballbot_model::Model;

    fn params(urdf: &str) -> BallbotParams {
        let m = Model::from_urdf_str(urdf).unwrap_or_else(|e| panic!("{e}"));
        BallbotParams::from_model(&m, &vec![0.0; m.nv()]).unwrap_or_else(|e| panic!("{e}"))
    }

    const URDF7: &str = Variant::SevenDof.urdf();
    const URDF2: &str = Variant::TwoDof.urdf();

    #[test]
    fn placed_poles_are_the_closed_loop_poles_of_the_cascade() {
        let spec = DesignSpec::default();
        for urdf in [URDF7, URDF2] {
            let p = params(urdf);
            for plane in [&p.x, &p.y] {
                let g = design_plane(plane, &spec).unwrap_or_else(|e| panic!("{e}"));
                let got = continuous_poles(plane, &g);
                let mut want = spec.target_poles();
                sort_poles(&mut want);
                for (a, b) in got.iter().zip(want.iter()) {
                    assert!((a - b).norm() < 1e-6 * b.norm().max(1.0), "{a} vs {b}");
                }
            }
        }
    }

    #[test]
    fn pure_pd_outer_loop_is_realisable() {
        let spec = DesignSpec { outer_integral: 0.0, ..DesignSpec::default() };
        let p = params(URDF7);
        let g = design_plane(&p.x, &spec).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(g.ki_pos, 0.0);
        assert!(continuous_poles(&p.x, &g).iter().filter(|z| z.norm() > 1e-6).all(|z| z.re < 0.0));
    }

    #[test]
    fn discrete_loop_is_stable_with_margin() {
        let p = params(URDF7);
        let d = BalanceDesign::new(&p, &DesignSpec::default()).unwrap_or_else(|e| panic!("{e}"));
        println!("{d}");
        assert!(d.is_stable());
        for m in &d.margins {
            assert!(m.gain_low < 0.5 && m.gain_high > 2.0, "{m:?}");
            assert!(m.delay_ticks >= 5, "{m:?}");
        }
    }

    #[test]
    fn naive_separated_design_is_unstable_on_the_full_model() {
        // Inner PID for phi_ddot = a phi - b tau and outer PD for p_ddot = k_phi phi_d, each
        // placed alone (the design the exact mapping replaces).
        let p = params(URDF7).x;
        let (a, b, k) = (p.lean_stiffness(), p.lean_input_gain(), p.accel_per_lean());
        let (wi, zi, si, wo, zo) = (10.0, 0.7, 5.0, 1.0, 0.8);
        let g = PlaneGains {
            kd_lean: (2.0 * zi * wi + si) / b,
            kp_lean: (wi * wi + 2.0 * zi * wi * si + a) / b,
            ki_lean: wi * wi * si / b,
            kp_pos: wo * wo / k,
            ki_pos: 0.0,
            kd_pos: 2.0 * zo * wo / k,
        };
        assert!(continuous_poles(&p, &g).iter().any(|z| z.re > 0.0));
    }
}
