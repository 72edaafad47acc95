//! The full nonlinear driveline of paper section 2, as a pure function of
//! state, inputs and parameters. No I/O, no allocation in [`Driveline::step`].
//!
//! Chain (engine side → road):
//! engine + flywheel (I_f) —[dry clutch, reset-integrator friction, eq. 1–3]—
//! clutch disc (I_d) —[two-stage damper k_c1/k_c2 + stop, damping c_c, eq. 4–5]—
//! gearbox (overall ratio n) — transmission output (I_t, b_t, eq. 7) —
//! [driveshaft k_s, c_s with backlash 2α as modified dead zone, eq. 12–14] —
//! two driven wheels (2·I_w, eq. 8) —[Pacejka tire, slip eq. 15 through a
//! relaxation length]— vehicle (m, aero, rolling, gradient, eq. 9–11).
//!
//! Integration: classic RK4 at a fixed internal step (default 0.1 ms) inside
//! the 1 ms tick; inputs are held over the tick (zero-order hold, as a
//! sampled actuator and engine would deliver them). Stick–slip and backlash
//! are event-free: the right-hand side switches, the integrator does not.

use crate::params::{ClutchModel, DrivelineParams, ParamError, Switch, TireModel};

// The right-hand side, one function per physical concern.
mod rhs;

/// Number of integrated states (see the index constants).
pub const N_STATES: usize = 14;

// State indices. Angles are relative twists, so none grows without bound.
const ENGINE_SPEED: usize = 0; // ω_f [rad/s]
const BRISTLE: usize = 1; // reset-integrator deflection z [rad]
const DISC_SPEED: usize = 2; // ω_d [rad/s]
const DAMPER_TWIST: usize = 3; // θ_c = θ_d − n·θ_t [rad]
const TRANS_SPEED: usize = 4; // ω_t [rad/s] (gearbox output side)
const SHAFT_TWIST: usize = 5; // θ_rel = θ_t − θ_w [rad]
const WHEEL_SPEED: usize = 6; // ω_w [rad/s]
const TIRE_SLIP: usize = 7; // κ [-]
const VEHICLE_SPEED: usize = 8; // v [m/s]
const POSITION: usize = 9; // x [m]
const ENGINE_WORK: usize = 10; // ∫T_f·ω_f dt [J]
const CLUTCH_WORK: usize = 11; // ∫|T_fric·ω_slip| dt [J]  (wear)
const SLIP_ANGLE: usize = 12; // ∫|ω_slip| dt [rad]        (wear)
const OTHER_LOSS: usize = 13; // dampers, shaft, tire slip, aero, rolling, gradient [J]

/// Plant inputs, held constant over one tick.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantInputs {
    /// Engine (flywheel) torque T_f [Nm].
    pub engine_torque_nm: f64,
    /// Clutch clamp force N [N] (from the actuator).
    pub clamp_force_n: f64,
    /// Road gradient β [rad], positive uphill.
    pub road_gradient_rad: f64,
}

/// Integrated state of the driveline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivelineState {
    x: [f64; N_STATES],
}

impl DrivelineState {
    pub fn engine_speed_rad_s(&self) -> f64 {
        self.x[ENGINE_SPEED]
    }
    pub fn clutch_bristle_rad(&self) -> f64 {
        self.x[BRISTLE]
    }
    pub fn clutch_disc_speed_rad_s(&self) -> f64 {
        self.x[DISC_SPEED]
    }
    pub fn damper_twist_rad(&self) -> f64 {
        self.x[DAMPER_TWIST]
    }
    pub fn transmission_speed_rad_s(&self) -> f64 {
        self.x[TRANS_SPEED]
    }
    pub fn shaft_twist_rad(&self) -> f64 {
        self.x[SHAFT_TWIST]
    }
    pub fn wheel_speed_rad_s(&self) -> f64 {
        self.x[WHEEL_SPEED]
    }
    pub fn tire_slip(&self) -> f64 {
        self.x[TIRE_SLIP]
    }
    pub fn vehicle_speed_mps(&self) -> f64 {
        self.x[VEHICLE_SPEED]
    }
    pub fn vehicle_position_m(&self) -> f64 {
        self.x[POSITION]
    }
    pub fn engine_work_j(&self) -> f64 {
        self.x[ENGINE_WORK]
    }
    /// Clutch friction work ∫|T_fric·ω_slip| dt [J] (wear).
    pub fn clutch_work_j(&self) -> f64 {
        self.x[CLUTCH_WORK]
    }
    /// Clutch slip angle ∫|ω_slip| dt [rad] (wear).
    pub fn clutch_slip_angle_rad(&self) -> f64 {
        self.x[SLIP_ANGLE]
    }
    /// Energy dissipated outside the clutch interface [J].
    pub fn other_losses_j(&self) -> f64 {
        self.x[OTHER_LOSS]
    }
    pub fn clutch_slip_speed_rad_s(&self) -> f64 {
        self.x[ENGINE_SPEED] - self.x[DISC_SPEED]
    }
    /// Raw state vector (for determinism checks).
    pub fn as_array(&self) -> &[f64; N_STATES] {
        &self.x
    }
    pub fn is_finite(&self) -> bool {
        self.x.iter().all(|v| v.is_finite())
    }

    /// Car at rest, engine turning at `engine_speed_rad_s`, clutch open
    /// (for drive-away tests).
    pub fn standstill(engine_speed_rad_s: f64) -> Self {
        let mut x = [0.0; N_STATES];
        x[ENGINE_SPEED] = engine_speed_rad_s;
        DrivelineState { x }
    }
}

/// Signals derived from the state and inputs (what is logged).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlantOutputs {
    pub engine_torque_nm: f64,
    pub clamp_force_n: f64,
    /// Torque through the friction interface [Nm].
    pub clutch_friction_torque_nm: f64,
    /// Slip friction capacity μ_slip·N·r_c·faces [Nm].
    pub clutch_capacity_nm: f64,
    pub clutch_stuck: bool,
    /// Damper torque T_c = T_ck + c_c·θ̇_c [Nm].
    pub damper_torque_nm: f64,
    /// Driveshaft torque T_d [Nm] (eq. 14).
    pub shaft_torque_nm: f64,
    pub backlash_contact: bool,
    /// Total driven-axle tire force F_t [N].
    pub tire_force_n: f64,
    /// Vehicle longitudinal acceleration v̇ [m/s²].
    pub vehicle_accel_mps2: f64,
    /// Wheel angular acceleration ω̇_w [rad/s²].
    pub wheel_accel_rad_s2: f64,
}

/// Parameters resolved for one gear into the constants the right-hand side
/// needs, so [`Driveline::step`] does no lookups.
#[derive(Debug, Clone, Copy)]
struct Resolved {
    ratio: f64,
    engine_inertia: f64,
    disc_inertia: f64,
    trans_inertia: f64,
    trans_damping: f64,
    /// Engine-side inertia of the locked chain (rigid clutch) [kg·m²].
    locked_inertia: f64,
    friction_arm_m: f64, // r_c·faces
    mu_slip: f64,
    mu_stick: f64,
    stribeck_speed: f64,
    mu_viscous: f64,
    stick_deflection: f64,
    stick_damping_ratio: f64,
    /// Reduced inertia of the stuck bristle mode (flywheel ↔ disc) [kg·m²].
    stick_inertia: f64,
    k1: f64,
    k2: f64,
    theta1: f64,
    theta_stop: f64,
    k_stop: f64,
    damper_damping: f64,
    shaft_k: f64,
    shaft_c: f64,
    half_lash: f64,
    wheels_inertia: f64, // 2·I_w
    wheel_radius: f64,
    tire_b: f64,
    tire_c: f64,
    tire_e: f64,
    tire_peak_n: f64, // D·F_z
    relaxation: f64,
    mass: f64,
    gravity: f64,
    drag: f64, // ½·ρ·C_d·A
    rolling: f64,
    rolling_threshold: f64,
    rigid_clutch: bool,
    rigid_tire: bool,
    resistance: bool,
    step: f64,
    substeps: u32,
}

/// One driveline, parameterised for one gear.
#[derive(Debug, Clone)]
pub struct Driveline {
    r: Resolved,
    state: DrivelineState,
    gear: u32,
}

/// Input-dependent constants, computed once per tick instead of in each of
/// the 4·substeps right-hand-side evaluations (trigonometry and square roots
/// dominate the cost otherwise).
#[derive(Clone, Copy)]
struct TickConsts {
    cos_gradient: f64,
    sin_gradient: f64,
    clamp_n: f64,
    k_stick: f64,
    b_stick: f64,
    /// Tire force linearised at the start of each substep, F ≈ F0 + F'·(κ − κ0):
    /// one magic-formula evaluation per substep instead of four (κ moves by
    /// ~1e-6 within 0.1 ms; the step-convergence test covers the error).
    tire_kappa0: f64,
    tire_f0: f64,
    tire_df: f64,
}

impl Driveline {
    /// Build for `gear` (1..=5) at the all-zero state; use [`crate::equilibrium`]
    /// or [`Driveline::set_state`] to start somewhere meaningful.
    pub fn new(p: &DrivelineParams, gear: u32) -> Result<Self, ParamError> {
        p.validate()?;
        let n = p.gear_ratio(gear)?;
        let rigid_clutch = p.model.clutch == ClutchModel::Rigid;
        let engine = p.engine.flywheel_inertia_kg_m2;
        let disc = p.clutch.disc_inertia_kg_m2;
        let trans = p.transmission.inertia_kg_m2;
        // Explicit RK4 is stable for real eigenvalues down to about −2.78/h.
        // The stiffest mode is the small transmission inertia between the
        // damper (reflected ×n²) and the driveshaft; in low gears its damping
        // rate exceeds what sim.step_s allows, so refine the step there.
        let substeps = {
            let requested = (p.sim.tick_s / p.sim.step_s).round() as u32;
            let stable = if rigid_clutch {
                f64::INFINITY
            } else {
                let damping_rate = (p.damper.damping_nm_s_per_rad * n * n
                    + p.driveshaft.damping_nm_s_per_rad
                    + p.transmission.damping_nm_s_per_rad)
                    / trans;
                let stiffness_rate = ((p.damper.stop_stiffness_nm_per_rad * n * n
                    + p.driveshaft.stiffness_nm_per_rad)
                    / trans)
                    .sqrt();
                (2.5 / damping_rate).min(2.5 / stiffness_rate)
            };
            requested.max((p.sim.tick_s / stable).ceil() as u32)
        };
        let r = Resolved {
            ratio: n,
            engine_inertia: engine,
            disc_inertia: disc,
            trans_inertia: trans,
            trans_damping: p.transmission.damping_nm_s_per_rad,
            locked_inertia: engine + disc + trans / (n * n),
            friction_arm_m: p.clutch_torque_per_mu_n(),
            mu_slip: p.clutch.mu_slip,
            mu_stick: p.clutch.mu_stick,
            stribeck_speed: p.clutch.stribeck_speed_rad_s,
            mu_viscous: p.clutch.mu_viscous_s_per_rad,
            stick_deflection: p.clutch.stick_deflection_rad,
            stick_damping_ratio: p.clutch.stick_damping_ratio,
            stick_inertia: if rigid_clutch {
                0.0
            } else {
                engine * disc / (engine + disc)
            },
            k1: p.damper.stiffness1_nm_per_rad,
            k2: p.damper.stiffness2_nm_per_rad,
            theta1: p.damper.stage1_limit_rad,
            theta_stop: p.damper.stop_angle_rad,
            k_stop: p.damper.stop_stiffness_nm_per_rad,
            damper_damping: p.damper.damping_nm_s_per_rad,
            shaft_k: p.driveshaft.stiffness_nm_per_rad,
            shaft_c: p.driveshaft.damping_nm_s_per_rad,
            half_lash: if p.model.backlash == Switch::On {
                0.5 * p.driveshaft.backlash_rad
            } else {
                0.0
            },
            wheels_inertia: 2.0 * p.wheel.inertia_kg_m2,
            wheel_radius: p.wheel.radius_m,
            tire_b: p.tire.pacejka_b,
            tire_c: p.tire.pacejka_c,
            tire_e: p.tire.pacejka_e,
            tire_peak_n: p.tire.pacejka_d
                * p.vehicle.driven_axle_load_fraction
                * p.vehicle.mass_kg
                * p.vehicle.gravity_mps2,
            relaxation: p.tire.relaxation_length_m,
            mass: p.vehicle.mass_kg,
            gravity: p.vehicle.gravity_mps2,
            drag: 0.5
                * p.vehicle.air_density_kg_m3
                * p.vehicle.drag_coefficient
                * p.vehicle.frontal_area_m2,
            rolling: p.vehicle.rolling_resistance,
            rolling_threshold: p.vehicle.rolling_speed_threshold_mps,
            rigid_clutch,
            rigid_tire: p.model.tire == TireModel::Rigid,
            resistance: p.model.resistance == Switch::On,
            step: p.sim.tick_s / substeps as f64,
            substeps,
        };
        Ok(Driveline {
            r,
            state: DrivelineState { x: [0.0; N_STATES] },
            gear,
        })
    }

    pub fn gear(&self) -> u32 {
        self.gear
    }
    /// Internal RK4 steps per tick (sim.step_s, refined where stability needs it).
    pub fn substeps(&self) -> u32 {
        self.r.substeps
    }
    pub fn ratio(&self) -> f64 {
        self.r.ratio
    }
    pub fn state(&self) -> &DrivelineState {
        &self.state
    }
    pub fn wheel_radius_m(&self) -> f64 {
        self.r.wheel_radius
    }

    /// Replace the state (e.g. with an equilibrium). Constraints of the
    /// rigid switches are re-imposed.
    pub fn set_state(&mut self, s: DrivelineState) {
        self.state = s;
        self.enforce_constraints();
    }

    /// Advance one tick (`sim.tick_s`) with inputs held. Allocation-free.
    pub fn step(&mut self, u: &PlantInputs) {
        let h = self.r.step;
        let mut c = self.tick_consts(u);
        for _ in 0..self.r.substeps {
            let x = self.state.x;
            let (f0, df) = pacejka_with_slope(&self.r, x[TIRE_SLIP]);
            c.tire_kappa0 = x[TIRE_SLIP];
            c.tire_f0 = f0;
            c.tire_df = df;
            let k1 = self.rhs(&x, u, &c).dx;
            let k2 = self.rhs(&axpy(&x, 0.5 * h, &k1), u, &c).dx;
            let k3 = self.rhs(&axpy(&x, 0.5 * h, &k2), u, &c).dx;
            let k4 = self.rhs(&axpy(&x, h, &k3), u, &c).dx;
            let mut next = x;
            for i in 0..N_STATES {
                next[i] += h / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
            }
            self.state.x = next;
            self.enforce_constraints();
        }
    }

    /// Signals at the current state for inputs `u`.
    pub fn outputs(&self, u: &PlantInputs) -> PlantOutputs {
        let mut c = self.tick_consts(u);
        c.tire_kappa0 = self.state.x[TIRE_SLIP];
        c.tire_f0 = pacejka(&self.r, c.tire_kappa0);
        let rhs = self.rhs(&self.state.x, u, &c);
        let clamp = u.clamp_force_n.max(0.0);
        PlantOutputs {
            engine_torque_nm: u.engine_torque_nm,
            clamp_force_n: clamp,
            clutch_friction_torque_nm: rhs.friction_torque,
            clutch_capacity_nm: if self.r.rigid_clutch {
                f64::INFINITY
            } else {
                self.r.mu_slip * clamp * self.r.friction_arm_m
            },
            clutch_stuck: rhs.stuck,
            damper_torque_nm: rhs.damper_torque,
            shaft_torque_nm: rhs.shaft_torque,
            backlash_contact: rhs.contact,
            tire_force_n: rhs.tire_force,
            vehicle_accel_mps2: rhs.dx[VEHICLE_SPEED],
            wheel_accel_rad_s2: rhs.dx[WHEEL_SPEED],
        }
    }

    /// Energy stored in springs (damper, driveshaft, stuck bristle) [J].
    pub fn spring_energy_j(&self, clamp_force_n: f64) -> f64 {
        let r = &self.r;
        let x = &self.state.x;
        let damper = if r.rigid_clutch {
            0.0
        } else {
            damper_energy(r, x[DAMPER_TWIST])
        };
        let excess = (x[SHAFT_TWIST].abs() - r.half_lash).max(0.0);
        let k_stick = r.mu_stick * clamp_force_n.max(0.0) * r.friction_arm_m / r.stick_deflection;
        damper + 0.5 * r.shaft_k * excess * excess + 0.5 * k_stick * x[BRISTLE] * x[BRISTLE]
    }

    /// Kinetic energy of all inertias and the vehicle [J].
    pub fn kinetic_energy_j(&self) -> f64 {
        let r = &self.r;
        let x = &self.state.x;
        0.5 * r.engine_inertia * x[ENGINE_SPEED].powi(2)
            + 0.5 * r.disc_inertia * x[DISC_SPEED].powi(2)
            + 0.5 * r.trans_inertia * x[TRANS_SPEED].powi(2)
            + 0.5 * r.wheels_inertia * x[WHEEL_SPEED].powi(2)
            + 0.5 * r.mass * x[VEHICLE_SPEED].powi(2)
    }

    /// Build a state from physical quantities (used by the equilibrium solver).
    pub(crate) fn state_from(values: [(StateVar, f64); 9]) -> DrivelineState {
        let mut x = [0.0; N_STATES];
        for (var, v) in values {
            x[var as usize] = v;
        }
        DrivelineState { x }
    }

    fn enforce_constraints(&mut self) {
        let r = self.r;
        let x = &mut self.state.x;
        if r.rigid_clutch {
            x[DISC_SPEED] = x[ENGINE_SPEED];
            x[TRANS_SPEED] = x[ENGINE_SPEED] / r.ratio;
            x[DAMPER_TWIST] = 0.0;
            x[BRISTLE] = 0.0;
        } else {
            // The reset integrator never holds more than its threshold.
            x[BRISTLE] = x[BRISTLE].clamp(-r.stick_deflection, r.stick_deflection);
        }
        if r.rigid_tire {
            x[VEHICLE_SPEED] = r.wheel_radius * x[WHEEL_SPEED];
            x[TIRE_SLIP] = 0.0;
        }
    }

    fn tick_consts(&self, u: &PlantInputs) -> TickConsts {
        let r = &self.r;
        let clamp_n = u.clamp_force_n.max(0.0);
        let k_stick = r.mu_stick * clamp_n * r.friction_arm_m / r.stick_deflection;
        TickConsts {
            cos_gradient: u.road_gradient_rad.cos(),
            sin_gradient: u.road_gradient_rad.sin(),
            clamp_n,
            k_stick,
            b_stick: 2.0 * r.stick_damping_ratio * (k_stick * r.stick_inertia).sqrt(),
            tire_kappa0: 0.0,
            tire_f0: 0.0,
            tire_df: 0.0,
        }
    }
}

/// Indices for building states by name.
#[derive(Debug, Clone, Copy)]
#[repr(usize)]
pub(crate) enum StateVar {
    EngineSpeed = ENGINE_SPEED,
    Bristle = BRISTLE,
    DiscSpeed = DISC_SPEED,
    DamperTwist = DAMPER_TWIST,
    TransSpeed = TRANS_SPEED,
    ShaftTwist = SHAFT_TWIST,
    WheelSpeed = WHEEL_SPEED,
    TireSlip = TIRE_SLIP,
    VehicleSpeed = VEHICLE_SPEED,
}

#[inline]
fn axpy(x: &[f64; N_STATES], h: f64, k: &[f64; N_STATES]) -> [f64; N_STATES] {
    let mut out = *x;
    for i in 0..N_STATES {
        out[i] += h * k[i];
    }
    out
}

/// Pacejka magic formula, total driven-axle force [N].
#[inline]
fn pacejka(r: &Resolved, kappa: f64) -> f64 {
    let bk = r.tire_b * kappa;
    r.tire_peak_n * (r.tire_c * (bk - r.tire_e * (bk - bk.atan())).atan()).sin()
}

/// Pacejka force and its slope dF/dκ [N] at slip κ (one sin_cos, two atan).
#[inline]
fn pacejka_with_slope(r: &Resolved, kappa: f64) -> (f64, f64) {
    let bk = r.tire_b * kappa;
    let phi = bk - r.tire_e * (bk - bk.atan());
    let dphi = r.tire_b - r.tire_e * (r.tire_b - r.tire_b / (1.0 + bk * bk));
    let (sin, cos) = (r.tire_c * phi.atan()).sin_cos();
    (
        r.tire_peak_n * sin,
        r.tire_peak_n * cos * r.tire_c / (1.0 + phi * phi) * dphi,
    )
}

/// The friction coefficient of a sliding clutch at slip speed `slip_rad_s`
/// (eq. 3: Stribeck + viscous): μ_stick at breakaway, falling towards
/// μ_slip, plus the viscous part.
#[inline]
pub fn sliding_mu(
    mu_slip: f64,
    mu_stick: f64,
    stribeck_speed_rad_s: f64,
    mu_viscous_s_per_rad: f64,
    slip_rad_s: f64,
) -> f64 {
    mu_slip
        + (mu_stick - mu_slip) * (-3.0 * slip_rad_s.abs() / stribeck_speed_rad_s).exp()
        + mu_viscous_s_per_rad * slip_rad_s.abs()
}

/// Two-stage damper spring torque T_ck(θ_c), eq. 5, odd-symmetric, with a
/// stiff stop beyond θ_c2.
#[inline]
fn damper_spring(r: &Resolved, twist: f64) -> f64 {
    let t = twist.abs();
    let mag = if t <= r.theta1 {
        r.k1 * t
    } else if t <= r.theta_stop {
        r.k1 * r.theta1 + r.k2 * (t - r.theta1)
    } else {
        r.k1 * r.theta1 + r.k2 * (r.theta_stop - r.theta1) + r.k_stop * (t - r.theta_stop)
    };
    mag.copysign(twist)
}

/// ∫ T_ck dθ from 0 to `twist` [J].
fn damper_energy(r: &Resolved, twist: f64) -> f64 {
    let t = twist.abs();
    let s1 = t.min(r.theta1);
    let mut e = 0.5 * r.k1 * s1 * s1;
    if t > r.theta1 {
        let s2 = t.min(r.theta_stop) - r.theta1;
        e += r.k1 * r.theta1 * s2 + 0.5 * r.k2 * s2 * s2;
    }
    if t > r.theta_stop {
        let s3 = t - r.theta_stop;
        let t_stop = r.k1 * r.theta1 + r.k2 * (r.theta_stop - r.theta1);
        e += t_stop * s3 + 0.5 * r.k_stop * s3 * s3;
    }
    e
}

/// Inverse of the damper spring: twist for torque `t` [rad].
pub(crate) fn damper_twist_for(p: &DrivelineParams, torque: f64) -> f64 {
    let d = &p.damper;
    let t1 = d.stiffness1_nm_per_rad * d.stage1_limit_rad;
    let t2 = t1 + d.stiffness2_nm_per_rad * (d.stop_angle_rad - d.stage1_limit_rad);
    let m = torque.abs();
    let twist = if m <= t1 {
        m / d.stiffness1_nm_per_rad
    } else if m <= t2 {
        d.stage1_limit_rad + (m - t1) / d.stiffness2_nm_per_rad
    } else {
        d.stop_angle_rad + (m - t2) / d.stop_stiffness_nm_per_rad
    };
    twist.copysign(torque)
}

/// Pacejka force for slip κ with the given params (for the equilibrium solver).
pub(crate) fn tire_force_for(p: &DrivelineParams, kappa: f64) -> f64 {
    let fz = p.vehicle.driven_axle_load_fraction * p.vehicle.mass_kg * p.vehicle.gravity_mps2;
    let bk = p.tire.pacejka_b * kappa;
    p.tire.pacejka_d
        * fz
        * (p.tire.pacejka_c * (bk - p.tire.pacejka_e * (bk - bk.atan())).atan()).sin()
}
