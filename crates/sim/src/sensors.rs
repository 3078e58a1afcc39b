//! Sensor models (2.3.1, Table A.1): the IMU (lean, yaw, rates), the drive encoders (ball
//! angles relative to the body), the arm absolute and incremental encoders and the joint
//! torque sensors. Each channel has a seeded bias and white noise, a quantisation step, a
//! sampling period, and the readings reach the controller a fixed number of ticks late.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::plant::MAX_ARM;

/// One sensor channel's error model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChannelSpec {
    /// The bias is drawn once per run, uniform in `[-bias_max, bias_max]`.
    pub bias_max: f64,
    /// Standard deviation of the white noise.
    pub noise_std: f64,
    /// Quantisation step (0: none).
    pub resolution: f64,
    /// Readings saturate at +-this (infinite: never).
    pub range: f64,
}

impl ChannelSpec {
    pub const EXACT: ChannelSpec = ChannelSpec { bias_max: 0.0, noise_std: 0.0, resolution: 0.0, range: f64::INFINITY };
}

/// Sensor suite configuration. Values and their thesis sources: `DERIVATION.md` §Sensors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensorConfig {
    /// Noise, bias and quantisation on (`false`: exact readings, for exact tests).
    pub noise: bool,
    /// Ticks between the state and the reading the controller gets.
    pub latency_ticks: usize,
    /// IMU sampling period (s).
    pub imu_period: f64,
    /// Encoder and torque-sensor sampling period (s).
    pub joint_period: f64,
    pub imu_lean: ChannelSpec,
    pub imu_yaw: ChannelSpec,
    pub imu_rate: ChannelSpec,
    pub drive_encoder: ChannelSpec,
    /// Per arm joint (1..7 of each arm; the 2-DOF arms use the entries of joints 1-2).
    pub arm_absolute: [ChannelSpec; 7],
    pub arm_incremental: [ChannelSpec; 7],
    pub arm_torque: [ChannelSpec; 7],
}

const DEG: f64 = std::f64::consts::PI / 180.0;
const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

impl Default for SensorConfig {
    fn default() -> Self {
        // Absolute encoders: 14 bit, +-0.25 deg (SENSO-Joint 100, joints 1-4); 16 bit,
        // +-0.1 deg (SENSO-Joint 75, joints 5-7). Incremental: 4096 / 3200 counts per motor
        // turn through gears 160 / 100. Torque: +-0.6 / 0.4 / 0.1 N m, range 200 / 80 / 20 N m.
        let abs = |bits: u32, acc_deg: f64| ChannelSpec {
            bias_max: 0.5 * acc_deg * DEG,
            noise_std: acc_deg * DEG / 6.0,
            resolution: TWO_PI / f64::from(1u32 << bits),
            range: f64::INFINITY,
        };
        let inc = |counts: f64, gear: f64| ChannelSpec {
            bias_max: 0.0,
            noise_std: 0.0,
            resolution: TWO_PI / (counts * gear),
            range: f64::INFINITY,
        };
        let torque = |acc: f64, range: f64| ChannelSpec {
            bias_max: 0.5 * acc,
            noise_std: acc / 6.0,
            resolution: range / 32768.0,
            range,
        };
        SensorConfig {
            noise: true,
            latency_ticks: 1,
            imu_period: 0.002,
            joint_period: 0.001,
            // VN-100: +-0.5 deg lean accuracy (2.3.1). The constant part is what is left after
            // the lean zero is calibrated: the pure ball PD holds a station error of about
            // 0.1 m per degree of it, and the thesis keeps station within +-0.01 m at rest
            // (3.3.1): with the noise, at most 0.08 deg.
            imu_lean: ChannelSpec {
                bias_max: 0.08 * DEG,
                noise_std: 0.2 * DEG / 3.0,
                resolution: 0.0,
                range: f64::INFINITY,
            },
            imu_yaw: ChannelSpec {
                bias_max: 0.3 * DEG,
                noise_std: 0.2 * DEG / 3.0,
                resolution: 0.0,
                range: f64::INFINITY,
            },
            imu_rate: ChannelSpec { bias_max: 0.002, noise_std: 0.0015, resolution: 0.0, range: 8.7 },
            // IMBD encoders: assumed 4096 counts per ball-equivalent turn (not in the thesis).
            drive_encoder: ChannelSpec {
                bias_max: 0.0,
                noise_std: 0.0,
                resolution: TWO_PI / 4096.0,
                range: f64::INFINITY,
            },
            arm_absolute: [
                abs(14, 0.25),
                abs(14, 0.25),
                abs(14, 0.25),
                abs(14, 0.25),
                abs(16, 0.1),
                abs(16, 0.1),
                abs(16, 0.1),
            ],
            arm_incremental: [
                inc(4096.0, 160.0),
                inc(4096.0, 160.0),
                inc(4096.0, 160.0),
                inc(4096.0, 160.0),
                inc(3200.0, 100.0),
                inc(3200.0, 100.0),
                inc(3200.0, 100.0),
            ],
            arm_torque: [
                torque(0.6, 200.0),
                torque(0.6, 200.0),
                torque(0.4, 80.0),
                torque(0.4, 80.0),
                torque(0.1, 20.0),
                torque(0.1, 20.0),
                torque(0.1, 20.0),
            ],
        }
    }
}

/// What the sensors report.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensors {
    /// Time the readings were taken.
    pub t: f64,
    /// IMU lean angles (lean x, lean y) and yaw (rad).
    pub lean: [f64; 2],
    pub yaw: f64,
    /// IMU rates of lean x, lean y, yaw (rad/s).
    pub rate: [f64; 3],
    /// Drive encoders: ball angles relative to the body (eq. 5.2), rad.
    pub ball_angle: [f64; 2],
    /// Number of arm joints in the arrays below (left arm first).
    pub n_arm: usize,
    /// Arm absolute encoders (rad).
    pub arm_position: [f64; MAX_ARM],
    /// Arm incremental (motor-side) encoders, scaled to the joint (rad).
    pub arm_position_incremental: [f64; MAX_ARM],
    /// Arm joint torque sensors (N m).
    pub arm_torque: [f64; MAX_ARM],
}

/// The true quantities the sensors look at.
#[derive(Clone, Copy, Debug)]
pub struct Truth<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub v: &'a [f64],
    pub theta: [f64; 2],
    /// Torque transmitted to each arm link after friction.
    pub arm_torque: &'a [f64],
}

const MAX_LATENCY: usize = 8;

/// Sensor state: biases, noise source, sample-and-hold and the latency line.
#[derive(Clone, Debug)]
pub struct SensorModel {
    config: SensorConfig,
    rng: ChaCha8Rng,
    bias_imu: [f64; 6],
    bias_arm_abs: [f64; MAX_ARM],
    bias_arm_torque: [f64; MAX_ARM],
    held: Sensors,
    next_imu: f64,
    next_joint: f64,
    line: [Sensors; MAX_LATENCY],
    head: usize,
    arm_dof: usize,
}

impl SensorModel {
    pub fn new(config: SensorConfig, seed: u64, arm_dof: usize) -> SensorModel {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let draw = |spec: &ChannelSpec, rng: &mut ChaCha8Rng| {
            if config.noise && spec.bias_max > 0.0 {
                rng.random_range(-spec.bias_max..=spec.bias_max)
            } else {
                0.0
            }
        };
        let mut bias_imu = [0.0; 6];
        for (i, b) in bias_imu.iter_mut().enumerate() {
            let spec = match i {
                0 | 1 => config.imu_lean,
                2 => config.imu_yaw,
                _ => config.imu_rate,
            };
            *b = draw(&spec, &mut rng);
        }
        let mut bias_arm_abs = [0.0; MAX_ARM];
        let mut bias_arm_torque = [0.0; MAX_ARM];
        for i in 0..(2 * arm_dof).min(MAX_ARM) {
            let j = joint_class(i, arm_dof);
            bias_arm_abs[i] = draw(&config.arm_absolute[j], &mut rng);
            bias_arm_torque[i] = draw(&config.arm_torque[j], &mut rng);
        }
        SensorModel {
            config,
            rng,
            bias_imu,
            bias_arm_abs,
            bias_arm_torque,
            held: Sensors { n_arm: 2 * arm_dof, ..Sensors::default() },
            next_imu: 0.0,
            next_joint: 0.0,
            line: [Sensors { n_arm: 2 * arm_dof, ..Sensors::default() }; MAX_LATENCY],
            head: 0,
            arm_dof,
        }
    }

    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    fn measure(&mut self, x: f64, bias: f64, spec: &ChannelSpec) -> f64 {
        if !self.config.noise {
            return x;
        }
        let noise: f64 =
            if spec.noise_std > 0.0 { self.rng.sample::<f64, _>(StandardNormal) * spec.noise_std } else { 0.0 };
        let mut y = x + bias + noise;
        if spec.resolution > 0.0 {
            y = (y / spec.resolution).round() * spec.resolution;
        }
        y.clamp(-spec.range, spec.range)
    }

    /// Sample the channels that are due at `truth.t`, push the readings into the latency
    /// line and return what the controller sees now.
    pub fn sample(&mut self, truth: &Truth<'_>) -> Sensors {
        let eps = 1e-9;
        if truth.t + eps >= self.next_imu {
            let c = self.config;
            let b = self.bias_imu;
            self.held.lean = [self.measure(truth.q[2], b[0], &c.imu_lean), self.measure(truth.q[3], b[1], &c.imu_lean)];
            self.held.yaw = self.measure(truth.q[4], b[2], &c.imu_yaw);
            self.held.rate = [
                self.measure(truth.v[2], b[3], &c.imu_rate),
                self.measure(truth.v[3], b[4], &c.imu_rate),
                self.measure(truth.v[4], b[5], &c.imu_rate),
            ];
            self.next_imu += self.config.imu_period;
            self.held.t = truth.t;
        }
        if truth.t + eps >= self.next_joint {
            let c = self.config;
            self.held.ball_angle = [
                self.measure(truth.theta[0], 0.0, &c.drive_encoder),
                self.measure(truth.theta[1], 0.0, &c.drive_encoder),
            ];
            let n = (2 * self.arm_dof).min(MAX_ARM);
            for i in 0..n {
                let j = joint_class(i, self.arm_dof);
                let q = truth.q.get(5 + i).copied().unwrap_or(0.0);
                let tau = truth.arm_torque.get(i).copied().unwrap_or(0.0);
                self.held.arm_position[i] = self.measure(q, self.bias_arm_abs[i], &c.arm_absolute[j]);
                self.held.arm_position_incremental[i] = self.measure(q, 0.0, &c.arm_incremental[j]);
                self.held.arm_torque[i] = self.measure(tau, self.bias_arm_torque[i], &c.arm_torque[j]);
            }
            self.next_joint += self.config.joint_period;
            self.held.t = truth.t;
        }
        let lat = self.config.latency_ticks.min(MAX_LATENCY - 1);
        self.line[self.head] = self.held;
        let out = self.line[(self.head + MAX_LATENCY - lat) % MAX_LATENCY];
        self.head = (self.head + 1) % MAX_LATENCY;
        out
    }
}

/// Index of the Table A.1 sensor class of arm coordinate `i`.
fn joint_class(i: usize, arm_dof: usize) -> usize {
    (i % arm_dof.max(1)).min(6)
}
