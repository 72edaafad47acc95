//! The right-hand side of the driveline's state equations
//! (`Driveline::rhs`), one inlined function per physical concern: the
//! driveshaft, the road load, wheels/tire/vehicle, and the engine side
//! (a locked chain, or the friction clutch with its damper). Pure and
//! allocation-free: it runs 4 times per RK4 substep.

use super::{
    damper_spring, sliding_mu, Driveline, PlantInputs, Resolved, TickConsts, BRISTLE, CLUTCH_WORK,
    DAMPER_TWIST, DISC_SPEED, ENGINE_SPEED, ENGINE_WORK, N_STATES, OTHER_LOSS, POSITION,
    SHAFT_TWIST, SLIP_ANGLE, TIRE_SLIP, TRANS_SPEED, VEHICLE_SPEED, WHEEL_SPEED,
};

/// Right-hand side result: derivative and the torques behind it.
#[derive(Clone, Copy)]
pub(super) struct Rhs {
    pub(super) dx: [f64; N_STATES],
    pub(super) friction_torque: f64,
    pub(super) stuck: bool,
    pub(super) damper_torque: f64,
    pub(super) shaft_torque: f64,
    pub(super) contact: bool,
    pub(super) tire_force: f64,
}

impl Driveline {
    /// The right-hand side. Pure; allocation-free. The road side first
    /// (the driveshaft torque drives the wheels and loads the transmission),
    /// then the engine side it loads, then the energy bookkeeping.
    #[inline]
    pub(super) fn rhs(&self, x: &[f64; N_STATES], u: &PlantInputs, c: &TickConsts) -> Rhs {
        let r = &self.r;
        let w_f = x[ENGINE_SPEED];
        let w_t = x[TRANS_SPEED];
        let v = x[VEHICLE_SPEED];
        let mut dx = [0.0; N_STATES];

        let dtheta = w_t - x[WHEEL_SPEED];
        let shaft = driveshaft(r, x[SHAFT_TWIST], dtheta);
        let f_resist = road_load_n(r, c, v);
        let tire = wheels_and_vehicle(r, c, x, shaft.torque_nm, f_resist, &mut dx);
        dx[SHAFT_TWIST] = dtheta;
        dx[POSITION] = v;

        let slip = w_f - x[DISC_SPEED];
        let engine_side = if r.rigid_clutch {
            locked_chain(r, u, w_t, shaft.torque_nm, &mut dx)
        } else {
            friction_clutch_chain(r, u, c, x, slip, shaft.torque_nm, &mut dx)
        };

        // Bookkeeping: the engine's work, the clutch's heat and slip angle
        // (wear), the losses everywhere else.
        dx[ENGINE_WORK] = u.engine_torque_nm * w_f;
        dx[CLUTCH_WORK] = (engine_side.friction_torque_nm * slip).abs();
        dx[SLIP_ANGLE] = slip.abs();
        dx[OTHER_LOSS] = engine_side.damper_loss_w
            + r.trans_damping * w_t * w_t
            + shaft.loss_w
            + tire.loss_w
            + f_resist * v;

        Rhs {
            dx,
            friction_torque: engine_side.friction_torque_nm,
            stuck: engine_side.stuck,
            damper_torque: engine_side.damper_torque_nm,
            shaft_torque: shaft.torque_nm,
            contact: shaft.contact,
            tire_force: tire.force_n,
        }
    }
}

/// The driveshaft's torque and what it dissipates.
#[derive(Clone, Copy)]
struct Driveshaft {
    /// T_d [Nm], after eq. 14's clipping.
    torque_nm: f64,
    /// Lash faces in contact (and pushing).
    contact: bool,
    /// Damping in contact, or spring energy released when clipped [W].
    loss_w: f64,
}

/// Driveshaft with backlash: modified dead zone, eq. 12–14, at twist
/// θ_rel [rad] and twist rate ω_t − ω_w [rad/s].
#[inline]
fn driveshaft(r: &Resolved, theta: f64, dtheta: f64) -> Driveshaft {
    let a = r.half_lash;
    let (t_dz, excess) = if theta > a {
        (r.shaft_k * (theta - a) + r.shaft_c * dtheta, theta - a)
    } else if theta < -a {
        (r.shaft_k * (theta + a) + r.shaft_c * dtheta, theta + a)
    } else {
        (0.0, 0.0)
    };
    // Eq. 14: the shaft can push but never pull the lash faces together.
    let pulling = (t_dz < 0.0 && theta > 0.0) || (t_dz > 0.0 && theta < 0.0);
    let t_d = if pulling { 0.0 } else { t_dz };
    let contact = excess != 0.0 && !pulling;
    // Shaft losses: damping in contact; in the clipped (pulling) case the
    // spring energy is released without doing work.
    let loss_w = if contact {
        r.shaft_c * dtheta * dtheta
    } else if excess != 0.0 {
        -r.shaft_k * excess * dtheta
    } else {
        0.0
    };
    Driveshaft {
        torque_nm: t_d,
        contact,
        loss_w,
    }
}

/// Road loads, eq. 9–11, at vehicle speed `v` [m/s]: aero + rolling
/// resistance (faded in near standstill) + gradient [N].
#[inline]
fn road_load_n(r: &Resolved, c: &TickConsts, v: f64) -> f64 {
    if !r.resistance {
        return 0.0;
    }
    // tanh saturates to ±1 in f64 beyond |x| = 20: skip it there.
    let x_roll = v / r.rolling_threshold;
    let fade = if x_roll.abs() > 20.0 {
        x_roll.signum()
    } else {
        x_roll.tanh()
    };
    let f_aero = r.drag * v * v.abs();
    let f_roll = r.rolling * r.mass * r.gravity * c.cos_gradient * fade;
    let f_grade = r.mass * r.gravity * c.sin_gradient;
    f_aero + f_roll + f_grade
}

/// The tire's force and what its slip dissipates.
#[derive(Clone, Copy)]
struct Tire {
    /// Total driven-axle tire force F_t [N].
    force_n: f64,
    /// F_t times the slip speed rω − v [W].
    loss_w: f64,
}

/// Wheels, tire and vehicle, eq. 8–11, 15–16: ω̇_w, v̇ and κ̇ into `dx`,
/// driven by the shaft torque T_d [Nm] against the road load [N].
#[inline]
fn wheels_and_vehicle(
    r: &Resolved,
    c: &TickConsts,
    x: &[f64; N_STATES],
    t_d: f64,
    f_resist: f64,
    dx: &mut [f64; N_STATES],
) -> Tire {
    let v = x[VEHICLE_SPEED];
    if r.rigid_tire {
        let j = r.wheels_inertia + r.mass * r.wheel_radius * r.wheel_radius;
        let dw = (t_d - r.wheel_radius * f_resist) / j;
        dx[WHEEL_SPEED] = dw;
        dx[VEHICLE_SPEED] = r.wheel_radius * dw;
        Tire {
            force_n: r.mass * dx[VEHICLE_SPEED] + f_resist,
            loss_w: 0.0,
        }
    } else {
        let kappa = x[TIRE_SLIP];
        let tire_force = c.tire_f0 + c.tire_df * (kappa - c.tire_kappa0);
        let contact_speed = r.wheel_radius * x[WHEEL_SPEED];
        // Relaxation: κ lags eq. 15's slip (rω − v)/max(|rω|, |v|) with
        // time constant σ/max(|rω|,|v|); at standstill it is a tread spring.
        let reference = contact_speed.abs().max(v.abs());
        dx[TIRE_SLIP] = ((contact_speed - v) - reference * kappa) / r.relaxation;
        dx[WHEEL_SPEED] = (t_d - r.wheel_radius * tire_force) / r.wheels_inertia;
        dx[VEHICLE_SPEED] = (tire_force - f_resist) / r.mass;
        Tire {
            force_n: tire_force,
            loss_w: tire_force * (contact_speed - v),
        }
    }
}

/// The torques through the clutch and the damper, and the damper's loss.
#[derive(Clone, Copy)]
struct EngineSide {
    /// Torque through the friction interface [Nm].
    friction_torque_nm: f64,
    stuck: bool,
    /// T_c [Nm].
    damper_torque_nm: f64,
    /// Damper damping loss [W].
    damper_loss_w: f64,
}

/// Engine side with a rigid clutch: flywheel, disc and transmission turn
/// as one locked inertia, loaded by the transmission damping and the shaft
/// torque T_d [Nm]; ω̇_f, ω̇_d and ω̇_t into `dx`. The clutch and damper
/// torques follow from the accelerations.
#[inline]
fn locked_chain(
    r: &Resolved,
    u: &PlantInputs,
    w_t: f64,
    t_d: f64,
    dx: &mut [f64; N_STATES],
) -> EngineSide {
    let n = r.ratio;
    let dw_f = (u.engine_torque_nm - (r.trans_damping * w_t + t_d) / n) / r.locked_inertia;
    dx[ENGINE_SPEED] = dw_f;
    dx[DISC_SPEED] = dw_f;
    dx[TRANS_SPEED] = dw_f / n;
    let friction_torque_nm = u.engine_torque_nm - r.engine_inertia * dw_f;
    EngineSide {
        friction_torque_nm,
        stuck: true,
        damper_torque_nm: friction_torque_nm - r.disc_inertia * dw_f,
        damper_loss_w: 0.0,
    }
}

/// Engine side with a friction clutch, eq. 1–7: flywheel, friction
/// interface at slip ω_f − ω_d [rad/s], disc, damper and transmission,
/// loaded by the shaft torque T_d [Nm]; ω̇_f, ż, ω̇_d, θ̇_c and ω̇_t into `dx`.
#[inline]
fn friction_clutch_chain(
    r: &Resolved,
    u: &PlantInputs,
    c: &TickConsts,
    x: &[f64; N_STATES],
    slip: f64,
    t_d: f64,
    dx: &mut [f64; N_STATES],
) -> EngineSide {
    let n = r.ratio;
    let w_t = x[TRANS_SPEED];
    let friction = clutch_friction(r, c, x[BRISTLE], slip);
    dx[BRISTLE] = friction.bristle_rate;
    let dtwist = x[DISC_SPEED] - n * w_t;
    let damper = damper_at(r, x[DAMPER_TWIST], dtwist);
    dx[ENGINE_SPEED] = (u.engine_torque_nm - friction.torque_nm) / r.engine_inertia;
    dx[DISC_SPEED] = (friction.torque_nm - damper.torque_nm) / r.disc_inertia;
    dx[DAMPER_TWIST] = dtwist;
    dx[TRANS_SPEED] = (n * damper.torque_nm - r.trans_damping * w_t - t_d) / r.trans_inertia;
    EngineSide {
        friction_torque_nm: friction.torque_nm,
        stuck: friction.stuck,
        damper_torque_nm: damper.torque_nm,
        damper_loss_w: damper.loss_w,
    }
}

/// What the friction interface transmits.
#[derive(Clone, Copy)]
struct Friction {
    /// T_fric [Nm].
    torque_nm: f64,
    stuck: bool,
    /// ż [rad/s]: the slip while stuck, 0 while sliding.
    bristle_rate: f64,
}

/// Reset integrator (Haessig & Friedland): the bristle deflection z [rad]
/// follows the slip [rad/s] until it reaches ±z_0, then the interface
/// slides (eq. 2–3). Without clamp force it transmits nothing.
#[inline]
fn clutch_friction(r: &Resolved, c: &TickConsts, z: f64, slip: f64) -> Friction {
    let z0 = r.stick_deflection;
    let sliding = (z >= z0 && slip > 0.0) || (z <= -z0 && slip < 0.0);
    let mut friction = if sliding {
        let mu = sliding_mu(r.mu_slip, r.mu_stick, r.stribeck_speed, r.mu_viscous, slip);
        Friction {
            torque_nm: mu * c.clamp_n * r.friction_arm_m * slip.signum(),
            stuck: false,
            bristle_rate: 0.0,
        }
    } else {
        Friction {
            torque_nm: c.k_stick * z + c.b_stick * slip,
            stuck: true,
            bristle_rate: slip,
        }
    };
    if c.clamp_n == 0.0 {
        friction.torque_nm = 0.0;
    }
    friction
}

/// The damper's torque and loss.
#[derive(Clone, Copy)]
struct Damper {
    /// T_c = T_ck(θ_c) + c_c·θ̇_c [Nm].
    torque_nm: f64,
    /// c_c·θ̇_c² [W].
    loss_w: f64,
}

/// The two-stage damper (eq. 4–5) at twist θ_c [rad] and twist rate
/// ω_d − n·ω_t [rad/s].
#[inline]
fn damper_at(r: &Resolved, twist: f64, dtwist: f64) -> Damper {
    Damper {
        torque_nm: damper_spring(r, twist) + r.damper_damping * dtwist,
        loss_w: r.damper_damping * dtwist * dtwist,
    }
}
