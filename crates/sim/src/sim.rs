//! The simulator: the plant integrated at a fixed step with actuators, sensors, payloads,
//! pushes, legs and scripted events. Same configuration and seed: bit-identical runs.

use ballbot_model::{FrameId, Inertia};
use nalgebra::DVector;

use crate::actuators::{applied_torque, Actuator, Friction};
use crate::error::SimError;
use crate::events::{Action, Event};
use crate::model_error::ModelError;
use crate::payload::{Attachment, Payload, PayloadSites};
use crate::plant::{Plant, Variant, BALL_X, BALL_Y, LEAN_X, LEAN_Y, MAX_NV, NB};
use crate::sensors::{SensorConfig, SensorModel, Sensors, Truth};

/// Largest number of inputs (drive x, drive y, yaw, 14 arm joints).
pub const MAX_NU: usize = MAX_NV - 2;
/// Pushes that can be active at the same time.
pub const MAX_PUSHES: usize = 16;
/// Rolling speed (m/s) below which the rolling resistance fades (a regularised Coulomb law).
const ROLLING_RESISTANCE_VELOCITY: f64 = 0.01;
/// Substeps of a step in which a slip may end.
const SLIP_END_SUBSTEPS: usize = 20;

/// Time integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// Classical fourth-order Runge-Kutta (default: energy drift ~1e-8 over 10 s at 1 ms).
    Rk4,
    /// Semi-implicit (symplectic) Euler: one dynamics evaluation a step, energy error O(dt).
    SemiImplicitEuler,
}

/// Actuator set: drive (both axes), yaw motor, and the arm joints (Table 4.3 classes).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActuatorConfig {
    pub drive: Actuator,
    pub yaw: Actuator,
    /// Per arm joint 1..7 (2-DOF arms use the entries of joints 1-2).
    pub arm: [Actuator; 7],
}

impl ActuatorConfig {
    /// The plant's actuator limits (`Robot::limits`: Table 4.3 for the arms, the URDF's
    /// assumed drive and yaw limits) with the assumed current-loop lag and friction of
    /// `DERIVATION.md` §Actuators.
    pub fn from_plant(plant: &Plant) -> ActuatorConfig {
        let limits = &plant.robot().limits;
        let lag = 2e-4;
        let harmonic = |coulomb: f64| Friction {
            viscous: 0.4 * coulomb,
            coulomb,
            stiction: 1.3 * coulomb,
            stribeck_velocity: 0.02,
            smoothing_velocity: 1e-3,
        };
        let arm_dof = plant.variant().arm_dof();
        let mut arm =
            [Actuator { torque_limit: 0.0, velocity_limit: 0.0, lag_time_constant: lag, friction: Friction::NONE }; 7];
        for (k, a) in arm.iter_mut().enumerate() {
            // A 2-DOF arm's joints 3-7 repeat its joint 2 (the slots stay unused).
            let joint = limits.arm().get(k.min(arm_dof - 1)).copied().unwrap_or_default();
            let coulomb = match k {
                0 | 1 => 1.0,
                2 | 3 => 0.8,
                _ => 0.2,
            };
            *a = Actuator {
                torque_limit: joint.torque,
                velocity_limit: joint.velocity,
                lag_time_constant: lag,
                friction: harmonic(coulomb),
            };
        }
        ActuatorConfig {
            drive: Actuator {
                torque_limit: limits.drive.torque,
                velocity_limit: limits.drive.velocity,
                lag_time_constant: lag,
                friction: Friction::NONE,
            },
            yaw: Actuator {
                torque_limit: limits.yaw.torque,
                velocity_limit: limits.yaw.velocity,
                lag_time_constant: lag,
                friction: harmonic(0.5),
            },
            arm,
        }
    }

    fn each(&mut self) -> impl Iterator<Item = &mut Actuator> {
        std::iter::once(&mut self.drive).chain(std::iter::once(&mut self.yaw)).chain(self.arm.iter_mut())
    }

    /// The same actuators without friction.
    pub fn without_friction(mut self) -> ActuatorConfig {
        self.each().for_each(|a| a.friction = Friction::NONE);
        self
    }

    /// The same actuators without the current-loop lag.
    pub fn without_lag(mut self) -> ActuatorConfig {
        self.each().for_each(|a| a.lag_time_constant = 0.0);
        self
    }

    /// The same actuators without friction and lag (ideal torque sources within the limits).
    pub fn ideal(self) -> ActuatorConfig {
        self.without_friction().without_lag()
    }
}

/// Simulator configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct SimConfig {
    pub variant: Variant,
    /// Integration step (s).
    pub dt: f64,
    pub seed: u64,
    pub integrator: Integrator,
    pub sensors: SensorConfig,
    /// `None`: from the URDF limits with the default lag and friction.
    pub actuators: Option<ActuatorConfig>,
    /// Joint friction on (`false`: frictionless joints, for conservation tests).
    pub friction: bool,
    /// Current-loop lag on (`false`: ideal torque sources).
    pub actuator_lag: bool,
    /// Tilt of the body from vertical beyond which the robot has fallen (rad).
    pub fall_angle: f64,
    /// Where a plank across the forearms (`Attachment::Forearms`) rests, as the fraction of
    /// the way from elbow to wrist (0.5: the forearm midpoints).
    pub plank_at: f64,
    /// How the plant differs from the nominal model its controller uses.
    pub model_error: ModelError,
}

impl SimConfig {
    pub fn new(variant: Variant) -> SimConfig {
        SimConfig {
            variant,
            dt: 1e-3,
            seed: 0,
            integrator: Integrator::Rk4,
            sensors: SensorConfig::default(),
            actuators: None,
            friction: true,
            actuator_lag: true,
            fall_angle: 20f64.to_radians(),
            plank_at: 0.5,
            model_error: ModelError::NOMINAL,
        }
    }
    /// No noise, no friction, no lag, no sensor latency: for exact tests.
    pub fn exact(variant: Variant) -> SimConfig {
        let mut c = SimConfig::new(variant);
        c.sensors.noise = false;
        c.sensors.latency_ticks = 0;
        c.friction = false;
        c.actuator_lag = false;
        c.fall_angle = std::f64::consts::PI;
        c
    }
    fn validate(&self) -> Result<(), SimError> {
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.01) {
            return Err(SimError::InvalidConfig { field: "dt", reason: format!("{} must be in (0, 0.01] s", self.dt) });
        }
        if !(self.fall_angle.is_finite() && self.fall_angle > 0.0) {
            return Err(SimError::InvalidConfig {
                field: "fall_angle",
                reason: format!("{} must be positive", self.fall_angle),
            });
        }
        if !(0.0..=1.0).contains(&self.plank_at) {
            return Err(SimError::InvalidConfig {
                field: "plank_at",
                reason: format!("{} must be in [0, 1] (elbow to wrist)", self.plank_at),
            });
        }
        if !(self.sensors.imu_period > 0.0 && self.sensors.joint_period > 0.0) {
            return Err(SimError::InvalidConfig { field: "sensor periods", reason: "must be positive".into() });
        }
        self.model_error.validate()
    }
}

/// The simulated robot's state.
#[derive(Clone, Debug, PartialEq)]
pub struct SimState {
    pub t: f64,
    /// Coordinates of SPEC.md §3: ball x, y; lean x, lean y; yaw; left arm; right arm.
    pub q: DVector<f64>,
    pub v: DVector<f64>,
    /// Ball angles relative to the body (the drive encoders' truth, eq. 5.2).
    pub theta: [f64; 2],
    /// The ball's rolling (m/s): its radius times its angular velocity about `+y` and `-x`.
    /// It is the ball's velocity while the ball grips the floor, and differs while it slips.
    pub roll: [f64; 2],
    /// The ball slips on the floor (`model_error.floor_friction`).
    pub slipping: bool,
    pub legs_deployed: bool,
    pub fell: bool,
    pub fall_time: Option<f64>,
    /// Work done by the actuators, by external pushes, and dissipated by friction (J).
    pub work_actuators: f64,
    pub work_external: f64,
    pub dissipated: f64,
}

#[derive(Clone, Copy, Debug)]
struct ActivePush {
    frame: FrameId,
    wrench: [f64; 6],
    until: f64,
}

/// Stage evaluation result.
#[derive(Clone, Copy, Debug, Default)]
struct Rates {
    theta_dot: [f64; 2],
    /// Force on the ball's rolling from the drive and the floor's rolling resistance (N).
    rolling_force: [f64; 2],
    power_actuators: f64,
    power_external: f64,
    power_friction: f64,
    /// Torque each actuator transmits to its link at this stage (applied minus friction).
    transmitted: [f64; MAX_NU],
}

/// The ballbot simulator.
#[derive(Clone, Debug)]
pub struct Sim {
    config: SimConfig,
    plant: Plant,
    actuators: [Actuator; MAX_NU],
    sensor_model: SensorModel,
    sites: PayloadSites,
    state: SimState,
    steps: u64,
    lag: [f64; MAX_NU],
    applied: [f64; MAX_NU],
    arm_torque: [f64; MAX_NU],
    payloads: [Option<Payload>; 4],
    /// Coordinates locked by `set_locked` (the legs lock the base on top of these).
    user_locked: [bool; MAX_NV],
    pushes: Vec<ActivePush>,
    events: Vec<Event>,
    next_event: usize,
    sensors: Sensors,
    initial_q: Vec<f64>,
    initial_v: Vec<f64>,
    /// The drive and yaw commands on their way (`model_error.drive_delay`), one per step, and
    /// the next slot.
    delay_line: Vec<[f64; 3]>,
    delay_at: usize,
    // RK4 workspaces
    q0: [f64; MAX_NV],
    v0: [f64; MAX_NV],
    qs: [f64; MAX_NV],
    vs: [f64; MAX_NV],
    dv: [f64; MAX_NV],
    roll0: [f64; 2],
    rolls: [f64; 2],
    droll: [f64; 2],
}

impl Sim {
    pub fn new(config: SimConfig) -> Result<Sim, SimError> {
        config.validate()?;
        let mut model = ballbot_model::Model::from_urdf_str(config.variant.urdf())?;
        config.model_error.apply_to(&mut model, config.variant)?;
        let mut plant = Plant::from_model(model, config.variant)?;
        plant.scale_ball_radius(config.model_error.ball_radius_scale);
        Sim::with_plant(config, plant)
    }

    /// A simulator of a given plant (e.g. a modified model).
    pub fn with_plant(config: SimConfig, plant: Plant) -> Result<Sim, SimError> {
        config.validate()?;
        let nv = plant.nv();
        let nu = plant.nu();
        let ac = config.actuators.unwrap_or_else(|| ActuatorConfig::from_plant(&plant));
        let ac = if config.friction { ac } else { ac.without_friction() };
        let ac = if config.actuator_lag { ac } else { ac.without_lag() };
        let arm_dof = config.variant.arm_dof();
        let mut actuators = [ac.drive; MAX_NU];
        actuators[2] = ac.yaw;
        for (k, actuator) in actuators.iter_mut().take(nu).skip(3).enumerate() {
            *actuator = ac.arm[(k % arm_dof).min(6)];
        }
        for actuator in &mut actuators {
            actuator.lag_time_constant *= config.model_error.current_lag_scale;
        }
        let delay_steps = (config.model_error.drive_delay / config.dt).round() as usize;
        let sites = PayloadSites::new(plant.model(), config.plank_at)?;
        let sensor_model = SensorModel::new(config.sensors, config.seed, arm_dof);
        let mut sim = Sim {
            state: SimState {
                t: 0.0,
                q: DVector::zeros(nv),
                v: DVector::zeros(nv),
                theta: [0.0; 2],
                roll: [0.0; 2],
                slipping: false,
                legs_deployed: false,
                fell: false,
                fall_time: None,
                work_actuators: 0.0,
                work_external: 0.0,
                dissipated: 0.0,
            },
            config,
            plant,
            actuators,
            sensor_model,
            sites,
            steps: 0,
            lag: [0.0; MAX_NU],
            applied: [0.0; MAX_NU],
            arm_torque: [0.0; MAX_NU],
            payloads: [None; 4],
            user_locked: [false; MAX_NV],
            pushes: Vec::with_capacity(MAX_PUSHES),
            events: Vec::new(),
            next_event: 0,
            sensors: Sensors::default(),
            initial_q: vec![0.0; nv],
            initial_v: vec![0.0; nv],
            delay_line: vec![[0.0; 3]; delay_steps],
            delay_at: 0,
            q0: [0.0; MAX_NV],
            v0: [0.0; MAX_NV],
            qs: [0.0; MAX_NV],
            vs: [0.0; MAX_NV],
            dv: [0.0; MAX_NV],
            roll0: [0.0; 2],
            rolls: [0.0; 2],
            droll: [0.0; 2],
        };
        sim.reset(None, None)?;
        Ok(sim)
    }

    /// The actuators of the inputs (drive x, drive y, yaw, the arm joints): limits, lag, friction.
    pub fn actuators(&self) -> &[Actuator] {
        self.actuators.get(..self.nu()).unwrap_or(&[])
    }
    pub fn config(&self) -> &SimConfig {
        &self.config
    }
    pub fn plant(&self) -> &Plant {
        &self.plant
    }
    pub fn state(&self) -> &SimState {
        &self.state
    }
    /// What the controller sees this tick.
    pub fn sensors(&self) -> &Sensors {
        &self.sensors
    }
    pub fn nv(&self) -> usize {
        self.plant.nv()
    }
    pub fn nu(&self) -> usize {
        self.plant.nu()
    }
    pub fn dt(&self) -> f64 {
        self.config.dt
    }
    /// Mean torque each actuator applied over the last step.
    pub fn applied_torques(&self) -> &[f64] {
        &self.applied[..self.nu()]
    }
    pub fn payload(&self, at: Attachment) -> Option<&Payload> {
        self.payloads[at.index()].as_ref()
    }
    /// Total mass of the payloads currently held.
    pub fn payload_mass(&self) -> f64 {
        self.payloads.iter().flatten().map(|p| p.mass).sum()
    }

    /// Back to time 0 at `(q, v)` (zeros when omitted); payloads, pushes and legs cleared,
    /// scheduled events rewound, the sensor noise re-seeded; locks set by `set_locked` stay.
    pub fn reset(&mut self, q: Option<&[f64]>, v: Option<&[f64]>) -> Result<(), SimError> {
        let nv = self.nv();
        for (argument, x) in [("q", q), ("v", v)] {
            if let Some(x) = x {
                check_vector(argument, x, nv)?;
            }
        }
        match q {
            Some(q) => self.initial_q.copy_from_slice(q),
            None => self.initial_q.fill(0.0),
        }
        match v {
            Some(v) => self.initial_v.copy_from_slice(v),
            None => self.initial_v.fill(0.0),
        }
        self.state.q.copy_from_slice(&self.initial_q);
        self.state.v.copy_from_slice(&self.initial_v);
        let r = self.plant.ball_radius();
        let q = &self.state.q;
        self.state.theta = [q[BALL_X] / r - q[LEAN_X], q[BALL_Y] / r - q[LEAN_Y]];
        self.grip();
        self.state.roll = [self.state.v[BALL_X], self.state.v[BALL_Y]];
        self.state.t = 0.0;
        self.state.fell = false;
        self.state.fall_time = None;
        self.state.work_actuators = 0.0;
        self.state.work_external = 0.0;
        self.state.dissipated = 0.0;
        self.steps = 0;
        self.delay_line.fill([0.0; 3]);
        self.delay_at = 0;
        self.lag = [0.0; MAX_NU];
        self.applied = [0.0; MAX_NU];
        self.arm_torque = [0.0; MAX_NU];
        self.payloads = [None; 4];
        self.update_payload_inertias()?;
        self.pushes.clear();
        self.next_event = 0;
        self.set_legs(false);
        self.sensor_model = SensorModel::new(self.config.sensors, self.config.seed, self.config.variant.arm_dof());
        self.sensors = self.sample_sensors();
        self.apply_due_events()?;
        Ok(())
    }

    /// Schedule an event (validated now; it acts when the simulation time reaches `t`).
    pub fn schedule(&mut self, event: Event) -> Result<(), SimError> {
        if !(event.t.is_finite() && event.t >= 0.0) {
            return Err(SimError::InvalidEvent { t: event.t, reason: "time must be finite and non-negative".into() });
        }
        match &event.action {
            Action::AttachPayload { payload, .. } => payload.validate()?,
            Action::SetPayloadMass { mass, .. } => Payload::point(*mass).validate()?,
            Action::Push { frame, wrench, duration } => {
                self.frame(frame)?;
                check_vector("wrench", wrench, 6)?;
                if !(duration.is_finite() && *duration > 0.0) {
                    return Err(SimError::InvalidEvent {
                        t: event.t,
                        reason: format!("push duration {duration} must be positive"),
                    });
                }
            }
            Action::RemovePayload { .. } | Action::DeployLegs | Action::RetractLegs => {}
        }
        let pos = self.events.partition_point(|e| e.t <= event.t);
        if pos < self.next_event {
            return Err(SimError::InvalidEvent {
                t: event.t,
                reason: format!("is in the past (t = {})", self.state.t),
            });
        }
        self.events.insert(pos, event);
        Ok(())
    }

    fn frame(&self, name: &str) -> Result<FrameId, SimError> {
        self.plant.model().frame_id(name).ok_or_else(|| SimError::UnknownFrame { name: name.to_owned() })
    }

    /// Attach (or replace) a payload now.
    pub fn add_payload(&mut self, at: Attachment, payload: Payload) -> Result<(), SimError> {
        payload.validate()?;
        let old = self.payloads[at.index()].replace(payload);
        if let Err(e) = self.update_payload_inertias() {
            self.payloads[at.index()] = old;
            self.update_payload_inertias()?;
            return Err(e);
        }
        Ok(())
    }

    /// Change a held payload's mass now, keeping its shape.
    pub fn set_payload_mass(&mut self, at: Attachment, mass: f64) -> Result<(), SimError> {
        Payload::point(mass).validate()?;
        let Some(p) = self.payloads[at.index()] else {
            return Err(SimError::InvalidPayload { reason: format!("no payload at {}", at.name()) });
        };
        self.add_payload(at, p.scaled(mass / p.mass))
    }

    /// Remove a payload now (returns it).
    pub fn remove_payload(&mut self, at: Attachment) -> Result<Option<Payload>, SimError> {
        let old = self.payloads[at.index()].take();
        self.update_payload_inertias()?;
        Ok(old)
    }

    /// Push frame `frame` with wrench `[force; moment]` (world-aligned, at the frame origin)
    /// for `duration` seconds from now.
    pub fn push(&mut self, frame: &str, wrench: [f64; 6], duration: f64) -> Result<(), SimError> {
        let id = self.frame(frame)?;
        check_vector("wrench", &wrench, 6)?;
        if !(duration.is_finite() && duration > 0.0) {
            return Err(SimError::InvalidEvent {
                t: self.state.t,
                reason: format!("push duration {duration} must be positive"),
            });
        }
        if self.pushes.len() >= MAX_PUSHES {
            return Err(SimError::TooManyPushes { capacity: MAX_PUSHES });
        }
        self.pushes.push(ActivePush { frame: id, wrench, until: self.state.t + duration });
        Ok(())
    }

    /// Deploy the legs: the base (ball and body) is held where it is, at rest.
    pub fn deploy_legs(&mut self) {
        self.set_legs(true);
    }
    /// Retract the legs: the robot must balance.
    pub fn retract_legs(&mut self) {
        self.set_legs(false);
    }

    fn set_legs(&mut self, deployed: bool) {
        for i in 0..NB {
            self.plant.set_locked(i, deployed || self.user_locked[i]);
            if deployed {
                self.state.v[i] = 0.0;
            }
        }
        self.state.legs_deployed = deployed;
        if deployed {
            self.grip();
            self.state.roll = [0.0; 2];
        }
    }

    /// The ball grips the floor (its rolling, which the caller sets, is its velocity).
    fn grip(&mut self) {
        self.state.slipping = false;
        self.plant.set_ball_grip(true);
    }

    /// The floor's normal force on the ball (N): the weight of robot and payloads across the
    /// floor (the body's vertical accelerations are small beside gravity).
    fn normal_force(&self) -> f64 {
        let model = self.plant.model();
        (model.total_mass() * -model.gravity().z).max(0.0)
    }

    /// Whether a slipping ball's slip could end within a step of `dt`: the drive and friction
    /// together change it at most at this rate.
    fn slip_may_end(&self, dt: f64) -> bool {
        if !self.state.slipping {
            return false;
        }
        let slip = (self.v0[BALL_X] - self.roll0[0]).hypot(self.v0[BALL_Y] - self.roll0[1]);
        let drive = self.applied[0].hypot(self.applied[1]) / self.plant.ball_radius();
        let friction = self.config.model_error.floor_friction * self.normal_force();
        slip <= (drive + friction) / self.plant.ball_rolling_mass() * dt
    }

    /// After an integration step (on the step's workspace): a gripping ball whose drive asked
    /// the floor for more than friction holds starts to slip; a slipping ball whose slip
    /// reversed within the step grips again, its rolling snapped onto its velocity (the
    /// rolling energy that takes is dissipated).
    fn update_grip(&mut self, rolling_force: [f64; 2], v_before: [f64; 2], slip_before: [f64; 2], h: f64) {
        let v = [self.v0[BALL_X], self.v0[BALL_Y]];
        if !self.state.slipping {
            self.roll0 = v;
        }
        if !self.config.model_error.slips() || self.state.legs_deployed {
            return;
        }
        let m = self.plant.ball_rolling_mass();
        if self.state.slipping {
            let slip = [v[0] - self.roll0[0], v[1] - self.roll0[1]];
            if slip[0] * slip_before[0] + slip[1] * slip_before[1] < 0.0 {
                let [a, b] = self.roll0;
                self.state.dissipated += 0.5 * m * (a * a + b * b - v[0] * v[0] - v[1] * v[1]);
                self.grip();
                self.roll0 = v;
            }
            return;
        }
        let held = |k: usize| rolling_force[k] - m * (v[k] - v_before[k]) / h;
        let limit = self.config.model_error.floor_friction * self.normal_force();
        if held(0).hypot(held(1)) > limit {
            self.state.slipping = true;
            self.plant.set_ball_grip(false);
        }
    }

    /// Change gravity (world frame, m/s^2), e.g. for conservation tests in free fall.
    pub fn set_gravity(&mut self, g: nalgebra::Vector3<f64>) {
        self.plant.model.set_gravity(g);
    }

    /// Lock or free any coordinate (tests and analysis: e.g. rigid arms). The legs keep the
    /// base locked while deployed.
    pub fn set_locked(&mut self, coordinate: usize, locked: bool) -> Result<(), SimError> {
        if coordinate >= self.nv() {
            return Err(SimError::InputLength { argument: "coordinate", expected: self.nv(), got: coordinate });
        }
        self.user_locked[coordinate] = locked;
        let legs = self.state.legs_deployed && coordinate < NB;
        self.plant.set_locked(coordinate, locked || legs);
        if locked {
            self.state.v[coordinate] = 0.0;
        }
        Ok(())
    }

    /// Drop every scheduled event.
    pub fn clear_events(&mut self) {
        self.events.clear();
        self.next_event = 0;
    }

    fn update_payload_inertias(&mut self) -> Result<(), SimError> {
        let sites = self.sites;
        let mut bodies = [0usize; 4];
        let mut inertia = [Inertia::ZERO; 4];
        let places = [sites.hands[0], sites.hands[1], sites.forearms[0], sites.forearms[1]];
        for (k, (body, _)) in places.iter().enumerate() {
            bodies[k] = *body;
            inertia[k] = self.plant.base_inertia(*body).copied().unwrap_or_default();
        }
        let mut add = |site: usize, p: &Payload| {
            let (body, placement) = places[site];
            let contribution = p.in_body(&placement);
            // Sites on the same body share one total.
            for k in 0..4 {
                if bodies[k] == body {
                    inertia[k] = inertia[k].add(&contribution);
                    break;
                }
            }
        };
        for at in Attachment::ALL {
            if let Some(p) = &self.payloads[at.index()] {
                match at {
                    Attachment::LeftHand => add(0, p),
                    Attachment::RightHand => add(1, p),
                    Attachment::BothHands => {
                        add(0, &p.scaled(0.5));
                        add(1, &p.scaled(0.5));
                    }
                    Attachment::Forearms => {
                        add(2, &p.scaled(0.5));
                        add(3, &p.scaled(0.5));
                    }
                }
            }
        }
        for k in 0..4 {
            if bodies[..k].contains(&bodies[k]) {
                continue;
            }
            self.plant.set_body_inertia(bodies[k], inertia[k])?;
        }
        Ok(())
    }

    fn apply_due_events(&mut self) -> Result<(), SimError> {
        let t = self.state.t + 1e-9 * self.config.dt;
        while let Some(event) = self.events.get(self.next_event) {
            if event.t > t {
                break;
            }
            let action = event.action.clone();
            self.next_event += 1;
            match action {
                Action::AttachPayload { at, payload } => self.add_payload(at, payload)?,
                Action::SetPayloadMass { at, mass } => self.set_payload_mass(at, mass)?,
                Action::RemovePayload { at } => {
                    self.remove_payload(at)?;
                }
                Action::Push { frame, wrench, duration } => self.push(&frame, wrench, duration)?,
                Action::DeployLegs => self.deploy_legs(),
                Action::RetractLegs => self.retract_legs(),
            }
        }
        Ok(())
    }

    /// Total mechanical energy of the robot and its payloads (J).
    pub fn energy(&mut self) -> Result<f64, SimError> {
        let tree = self.plant.energy(self.state.q.as_slice(), self.state.v.as_slice())?;
        let rolling = if self.state.slipping {
            let [a, b] = self.state.roll;
            0.5 * self.plant.ball_rolling_mass() * (a * a + b * b)
        } else {
            0.0
        };
        Ok(tree + rolling)
    }

    /// Advance one step with inputs `u` (drive x, drive y, yaw torques, then the arm joint
    /// torques, N m). A rejected input leaves the state untouched.
    pub fn step(&mut self, u: &[f64]) -> Result<&SimState, SimError> {
        if self.state.fell {
            return Err(SimError::Fallen { t: self.state.fall_time.unwrap_or(self.state.t) });
        }
        let nu = self.nu();
        check_vector("u", u, nu)?;
        self.apply_due_events()?;
        let nv = self.nv();
        let dt = self.config.dt;
        // The drive and yaw commands of `drive_delay` ago reach their motors now.
        let mut delayed = [0.0; MAX_NU];
        delayed[..nu].copy_from_slice(u);
        if let Some(slot) = self.delay_line.get_mut(self.delay_at) {
            let now = [u[0], u[1], u[2]];
            delayed[..3].copy_from_slice(slot);
            *slot = now;
            self.delay_at = (self.delay_at + 1) % self.delay_line.len();
        }
        // Actuators: limits and current-loop lag, constant over the step.
        let dk = self.plant.drive_kinematics_rolling(self.state.q.as_slice(), self.state.v.as_slice(), self.state.roll);
        let inputs = self.applied.iter_mut().zip(&self.actuators).zip(self.lag.iter_mut()).zip(&delayed[..nu]);
        for (i, (((applied, actuator), lag), &command)) in inputs.enumerate() {
            let vel = if i < 2 { dk.theta_dot[i] } else { self.state.v[i + 2] };
            *applied = applied_torque(actuator, command, vel, dt, lag);
        }
        self.q0[..nv].copy_from_slice(self.state.q.as_slice());
        self.v0[..nv].copy_from_slice(self.state.v.as_slice());
        self.roll0 = self.state.roll;
        // A slip that may end within the step is integrated in substeps: the sliding force
        // turns over where it ends, which one step would integrate as smooth.
        let substeps = if self.slip_may_end(dt) { SLIP_END_SUBSTEPS } else { 1 };
        let h = dt / substeps as f64;
        let mut dtheta = [0.0; 2];
        let mut power = Rates::default();
        for _ in 0..substeps {
            let v_before = [self.v0[BALL_X], self.v0[BALL_Y]];
            let slip_before = [v_before[0] - self.roll0[0], v_before[1] - self.roll0[1]];
            let (d, p) = match self.config.integrator {
                Integrator::Rk4 => self.rk4(h)?,
                Integrator::SemiImplicitEuler => self.semi_implicit_euler(h)?,
            };
            self.update_grip(p.rolling_force, v_before, slip_before, h);
            if substeps == 1 {
                (dtheta, power) = (d, p);
                continue;
            }
            let share = 1.0 / substeps as f64;
            for k in 0..2 {
                dtheta[k] += d[k];
            }
            power.power_actuators += p.power_actuators;
            power.power_external += p.power_external;
            power.power_friction += p.power_friction;
            for (acc, x) in power.transmitted.iter_mut().zip(p.transmitted.iter()) {
                *acc += share * x;
            }
        }
        self.state.q.copy_from_slice(&self.q0[..nv]);
        self.state.v.copy_from_slice(&self.v0[..nv]);
        self.state.roll = self.roll0;
        self.state.theta[0] += dtheta[0];
        self.state.theta[1] += dtheta[1];
        self.state.work_actuators += power.power_actuators;
        self.state.work_external += power.power_external;
        self.state.dissipated += power.power_friction;
        self.steps += 1;
        self.state.t = self.steps as f64 * dt;
        let t = self.state.t;
        self.pushes.retain(|p| p.until > t + 1e-9 * dt);
        // Torque reaching each arm link over the step (what the joint torque sensor reads):
        // the integrator's weighted mean of the stages' transmitted torques, the torque whose
        // impulse the link received this step.
        for i in 3..nu {
            self.arm_torque[i - 3] = power.transmitted[i];
        }
        let (lx, ly) = (self.state.q[LEAN_X], self.state.q[LEAN_Y]);
        let tilt = ballbot_model::ballbot::tilt(lx, ly);
        if tilt > self.config.fall_angle && !self.state.legs_deployed {
            self.state.fell = true;
            self.state.fall_time = Some(t);
        }
        self.sensors = self.sample_sensors();
        Ok(&self.state)
    }

    fn sample_sensors(&mut self) -> Sensors {
        // The IMU's lean from gravity: the lean from the floor, plus the slope and its bias.
        let mut q = [0.0; MAX_NV];
        let nv = self.nv();
        q[..nv].copy_from_slice(self.state.q.as_slice());
        let offset = self.config.model_error.lean_offset();
        q[LEAN_X] += offset[0];
        q[LEAN_Y] += offset[1];
        let truth = Truth {
            t: self.state.t,
            q: &q[..nv],
            v: self.state.v.as_slice(),
            theta: self.state.theta,
            arm_torque: &self.arm_torque[..self.nu().saturating_sub(3)],
        };
        self.sensor_model.sample(&truth)
    }

    /// Accelerations and rates at `(qs, vs)` into `dv`, with the step's applied torques.
    fn evaluate(&mut self) -> Result<Rates, SimError> {
        let nv = self.nv();
        let nu = self.nu();
        let (q, v) = (&self.qs[..nv], &self.vs[..nv]);
        let slipping = self.state.slipping;
        let roll = if slipping { self.rolls } else { [v[BALL_X], v[BALL_Y]] };
        let dk = self.plant.set_input_forces(q, v, roll, &self.applied[..nu]);
        let mut rates = Rates { theta_dot: dk.theta_dot, ..Rates::default() };
        rates.rolling_force = [self.plant.gen_force[BALL_X], self.plant.gen_force[BALL_Y]];
        if slipping {
            // The drive turns the slipping ball, not the robot: only friction moves the centre.
            self.plant.gen_force[BALL_X] = 0.0;
            self.plant.gen_force[BALL_Y] = 0.0;
        }
        let e = self.config.model_error;
        let normal = if e.slips() || e.rolling_resistance > 0.0 { self.normal_force() } else { 0.0 };
        if e.rolling_resistance > 0.0 {
            for (k, c) in [BALL_X, BALL_Y].into_iter().enumerate() {
                let f = e.rolling_resistance * normal * (roll[k] / ROLLING_RESISTANCE_VELOCITY).tanh();
                rates.rolling_force[k] -= f;
                rates.power_friction += f * roll[k];
                if !slipping {
                    self.plant.gen_force[c] -= f;
                }
            }
        }
        if slipping {
            let slip = [v[BALL_X] - roll[0], v[BALL_Y] - roll[1]];
            let speed = slip[0].hypot(slip[1]);
            let scale = if speed > 0.0 { e.floor_friction * normal / speed } else { 0.0 };
            let m = self.plant.ball_rolling_mass();
            for (k, c) in [BALL_X, BALL_Y].into_iter().enumerate() {
                let f = -scale * slip[k];
                self.plant.gen_force[c] += f;
                self.droll[k] = (rates.rolling_force[k] - f) / m;
            }
            rates.power_friction += scale * speed * speed;
        }
        rates.power_actuators = self.applied[0] * dk.theta_dot[0] + self.applied[1] * dk.theta_dot[1];
        for i in 2..nu {
            rates.power_actuators += self.applied[i] * v[i + 2];
        }
        rates.transmitted[..nu].copy_from_slice(&self.applied[..nu]);
        if self.config.friction {
            for i in 2..nu {
                let c = i + 2;
                let f = self.actuators[i].friction.torque(v[c]);
                self.plant.gen_force[c] -= f;
                rates.power_friction += f * v[c];
                rates.transmitted[i] -= f;
            }
        }
        for p in &self.pushes {
            rates.power_external += self.plant.add_wrench(q, p.frame, &p.wrench, v)?;
        }
        let qdd = self.plant.accelerations(q, v)?;
        self.dv[..nv].copy_from_slice(qdd.as_slice());
        Ok(rates)
    }

    fn rk4(&mut self, h: f64) -> Result<([f64; 2], Rates), SimError> {
        let nv = self.nv();
        let weights = [1.0, 2.0, 2.0, 1.0];
        let offsets = [0.0, 0.5, 0.5, 1.0];
        let mut acc_q = [0.0; MAX_NV];
        let mut acc_v = [0.0; MAX_NV];
        let mut theta = [0.0; 2];
        let mut total = Rates::default();
        let mut prev_v = [0.0; MAX_NV];
        let mut prev_a = [0.0; MAX_NV];
        let mut prev_droll = [0.0; 2];
        let mut acc_roll = [0.0; 2];
        for s in 0..4 {
            for i in 0..nv {
                self.qs[i] = self.q0[i] + offsets[s] * h * prev_v[i];
                self.vs[i] = self.v0[i] + offsets[s] * h * prev_a[i];
            }
            self.rolls = [0, 1].map(|k| self.roll0[k] + offsets[s] * h * prev_droll[k]);
            let r = self.evaluate()?;
            let w = weights[s] * h / 6.0;
            prev_v[..nv].copy_from_slice(&self.vs[..nv]);
            prev_a[..nv].copy_from_slice(&self.dv[..nv]);
            for i in 0..nv {
                acc_q[i] += w * prev_v[i];
                acc_v[i] += w * prev_a[i];
            }
            prev_droll = self.droll;
            for (k, acc) in acc_roll.iter_mut().enumerate() {
                *acc += w * prev_droll[k];
                total.rolling_force[k] += weights[s] / 6.0 * r.rolling_force[k];
            }
            theta[0] += w * r.theta_dot[0];
            theta[1] += w * r.theta_dot[1];
            total.power_actuators += w * r.power_actuators;
            total.power_external += w * r.power_external;
            total.power_friction += w * r.power_friction;
            for (acc, x) in total.transmitted.iter_mut().zip(r.transmitted.iter()) {
                *acc += weights[s] / 6.0 * x;
            }
        }
        for i in 0..nv {
            self.q0[i] += acc_q[i];
            self.v0[i] += acc_v[i];
        }
        if self.state.slipping {
            for (roll, acc) in self.roll0.iter_mut().zip(acc_roll) {
                *roll += acc;
            }
        }
        Ok((theta, total))
    }

    fn semi_implicit_euler(&mut self, h: f64) -> Result<([f64; 2], Rates), SimError> {
        let nv = self.nv();
        self.qs[..nv].copy_from_slice(&self.q0[..nv]);
        self.vs[..nv].copy_from_slice(&self.v0[..nv]);
        self.rolls = self.roll0;
        let r = self.evaluate()?;
        for i in 0..nv {
            self.v0[i] += h * self.dv[i];
            self.q0[i] += h * self.v0[i];
        }
        if self.state.slipping {
            for k in 0..2 {
                self.roll0[k] += h * self.droll[k];
            }
        }
        let scale = |x: f64| x * h;
        Ok((
            [scale(r.theta_dot[0]), scale(r.theta_dot[1])],
            Rates {
                theta_dot: r.theta_dot,
                rolling_force: r.rolling_force,
                power_actuators: scale(r.power_actuators),
                power_external: scale(r.power_external),
                power_friction: scale(r.power_friction),
                transmitted: r.transmitted,
            },
        ))
    }

    /// Continuous-time accelerations at `(q, v)` with actuator torques `tau` applied
    /// directly (no limits, lag or friction): for linearisation and model checks.
    pub fn forward_dynamics(&mut self, q: &[f64], v: &[f64], tau: &[f64]) -> Result<Vec<f64>, SimError> {
        let nv = self.nv();
        check_vector("q", q, nv)?;
        check_vector("v", v, nv)?;
        check_vector("tau", tau, self.nu())?;
        let saved = self.applied;
        let saved_friction = self.config.friction;
        self.applied[..tau.len()].copy_from_slice(tau);
        self.config.friction = false;
        self.qs[..nv].copy_from_slice(q);
        self.vs[..nv].copy_from_slice(v);
        self.rolls = [v[BALL_X], v[BALL_Y]];
        let r = self.evaluate();
        self.applied = saved;
        self.config.friction = saved_friction;
        r?;
        Ok(self.dv[..nv].to_vec())
    }
}

fn check_vector(argument: &'static str, x: &[f64], n: usize) -> Result<(), SimError> {
    if x.len() != n {
        return Err(SimError::InputLength { argument, expected: n, got: x.len() });
    }
    if let Some((index, value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(SimError::NonFiniteInput { argument, index, value: *value });
    }
    Ok(())
}
