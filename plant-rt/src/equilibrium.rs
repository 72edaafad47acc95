//! Initial conditions: static equilibrium (steady cruise) for a given engine
//! torque, or — where none exists or a speed is imposed — the steady state of
//! uniform acceleration. Springs are preloaded and the tire slip is at its
//! steady value, so a constant-torque run starts without a transient.

use crate::model::{damper_twist_for, tire_force_for, Driveline, DrivelineState, StateVar};
use crate::params::{ClutchModel, DrivelineParams, ParamError, Switch, TireModel};

/// What the driveline should be doing at t = 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingPoint {
    pub gear: u32,
    /// Engine torque held before t = 0 [Nm].
    pub engine_torque_nm: f64,
    /// Imposed vehicle speed [m/s]; `None` = the cruise speed of this torque.
    pub vehicle_speed_mps: Option<f64>,
    pub road_gradient_rad: f64,
    /// Clamp force at t = 0 [N].
    pub clamp_force_n: f64,
}

/// The solved operating point.
#[derive(Debug, Clone, Copy)]
pub struct Equilibrium {
    pub state: DrivelineState,
    /// Uniform acceleration of the whole chain [m/s²] (0 at cruise).
    pub vehicle_accel_mps2: f64,
    pub tire_force_n: f64,
}

/// Solve the operating point and return a driveline ready to run from it.
pub fn driveline_at(
    p: &DrivelineParams,
    op: &OperatingPoint,
) -> Result<(Driveline, Equilibrium), ParamError> {
    let eq = solve(p, op)?;
    let mut d = Driveline::new(p, op.gear)?;
    d.set_state(eq.state);
    Ok((d, eq))
}

fn resistance(p: &DrivelineParams, v: f64, gradient: f64) -> f64 {
    if p.model.resistance == Switch::Off {
        return 0.0;
    }
    let veh = &p.vehicle;
    0.5 * veh.air_density_kg_m3 * veh.drag_coefficient * veh.frontal_area_m2 * v * v.abs()
        + veh.rolling_resistance
            * veh.mass_kg
            * veh.gravity_mps2
            * gradient.cos()
            * (v / veh.rolling_speed_threshold_mps).tanh()
        + veh.mass_kg * veh.gravity_mps2 * gradient.sin()
}

/// Steady slip κ delivering tire force `f` (inverse Pacejka below the peak).
fn slip_for_force(p: &DrivelineParams, f: f64) -> Result<f64, ParamError> {
    if p.model.tire == TireModel::Rigid || f == 0.0 {
        return Ok(0.0);
    }
    // Peak slip: bisection on the monotone rising branch.
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        let rising = tire_force_for(p, mid + 1e-9) > tire_force_for(p, mid);
        if rising {
            lo = mid
        } else {
            hi = mid
        }
    }
    let peak_slip = lo;
    let peak = tire_force_for(p, peak_slip);
    if f.abs() >= peak {
        return Err(ParamError::new(
            "scenario.initial_engine_torque",
            format!(
                "needs {:.0} N of tire force, more than the tire's peak {:.0} N",
                f.abs(),
                peak
            ),
        ));
    }
    let (mut lo, mut hi) = (0.0, peak_slip);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if tire_force_for(p, mid) < f.abs() {
            lo = mid
        } else {
            hi = mid
        }
    }
    Ok((0.5 * (lo + hi)).copysign(f))
}

/// Solve the operating point.
pub fn solve(p: &DrivelineParams, op: &OperatingPoint) -> Result<Equilibrium, ParamError> {
    p.validate()?;
    let chain = Chain::new(p, op)?;
    let (v, a, kappa) = speed_and_slip(&chain, op)?;
    let Chain {
        n,
        r,
        i_d,
        i_t,
        i_w2,
        b_t,
        ..
    } = chain;
    let g = chain.wheel_gain(kappa);
    let w_w = g * v;
    let alpha_w = g * a;
    let f_t = chain.tire_force(v, a);
    let t_d = i_w2 * alpha_w + r * f_t;
    let shaft_twist = shaft_twist_for(p, t_d);
    let t_c = (i_t * alpha_w + b_t * w_w + t_d) / n;
    let t_fric = i_d * n * alpha_w + t_c;
    let (damper_twist, bristle) = clutch_preload(p, op, t_c, t_fric)?;
    let state = Driveline::state_from([
        (StateVar::EngineSpeed, n * w_w),
        (StateVar::Bristle, bristle),
        (StateVar::DiscSpeed, n * w_w),
        (StateVar::DamperTwist, damper_twist),
        (StateVar::TransSpeed, w_w),
        (StateVar::ShaftTwist, shaft_twist),
        (StateVar::WheelSpeed, w_w),
        (StateVar::TireSlip, kappa),
        (StateVar::VehicleSpeed, v),
    ]);
    Ok(Equilibrium {
        state,
        vehicle_accel_mps2: a,
        tire_force_n: f_t,
    })
}

/// The driveline in gear moving as one body (every speed proportional to
/// the vehicle's), with the engine torque held: what the steady states are
/// solved on.
#[derive(Clone, Copy)]
struct Chain<'a> {
    p: &'a DrivelineParams,
    /// Overall ratio n.
    n: f64,
    /// Wheel radius r_w [m].
    r: f64,
    /// Vehicle mass [kg].
    m: f64,
    /// Flywheel, disc, transmission and both wheels' inertias [kg·m²].
    i_f: f64,
    i_d: f64,
    i_t: f64,
    i_w2: f64,
    /// Transmission damping [Nm·s/rad].
    b_t: f64,
    /// Engine torque [Nm].
    t_f: f64,
    /// Road gradient [rad].
    gradient: f64,
}

impl<'a> Chain<'a> {
    /// The chain of `op`'s gear; the engine torque must be finite.
    fn new(p: &'a DrivelineParams, op: &OperatingPoint) -> Result<Self, ParamError> {
        let n = p.gear_ratio(op.gear)?;
        let t_f = op.engine_torque_nm;
        if !t_f.is_finite() {
            return Err(ParamError::new("scenario.engine_torque", "must be finite"));
        }
        Ok(Chain {
            p,
            n,
            r: p.wheel.radius_m,
            m: p.vehicle.mass_kg,
            i_f: p.engine.flywheel_inertia_kg_m2,
            i_d: p.clutch.disc_inertia_kg_m2,
            i_t: p.transmission.inertia_kg_m2,
            i_w2: 2.0 * p.wheel.inertia_kg_m2,
            b_t: p.transmission.damping_nm_s_per_rad,
            t_f,
            gradient: op.road_gradient_rad,
        })
    }

    /// ω_w = G·v with G from the steady slip: traction rω = v/(1−κ), braking rω = v(1+κ).
    #[inline]
    fn wheel_gain(&self, kappa: f64) -> f64 {
        if kappa >= 0.0 {
            1.0 / (self.r * (1.0 - kappa))
        } else {
            (1.0 + kappa) / self.r
        }
    }

    /// Uniform acceleration a of the whole chain at speed v with slip κ.
    #[inline]
    fn accel(&self, v: f64, kappa: f64) -> f64 {
        let (n, r, m) = (self.n, self.r, self.m);
        let g = self.wheel_gain(kappa);
        (n * self.t_f - self.b_t * g * v - r * resistance(self.p, v, self.gradient))
            / (n * n * g * (self.i_f + self.i_d) + g * (self.i_t + self.i_w2) + r * m)
    }

    /// Tire force [N] accelerating the vehicle at `a` against the road at `v`.
    #[inline]
    fn tire_force(&self, v: f64, a: f64) -> f64 {
        self.m * a + resistance(self.p, v, self.gradient)
    }
}

/// Speed, acceleration and tire slip that agree: the slip sets the wheel
/// gain, speed and acceleration set the tire force and so the slip;
/// iterated to a fixed point. The speed is `op`'s, or the cruise speed.
fn speed_and_slip(chain: &Chain, op: &OperatingPoint) -> Result<(f64, f64, f64), ParamError> {
    let mut kappa = 0.0;
    let mut v = op.vehicle_speed_mps.unwrap_or(0.0);
    let mut a = 0.0;
    for _ in 0..50 {
        match op.vehicle_speed_mps {
            Some(speed) => {
                v = speed;
                a = chain.accel(v, kappa);
            }
            None => {
                v = cruise_speed(chain, kappa, op.gear)?;
                a = 0.0;
            }
        }
        let f_t = chain.tire_force(v, a);
        let new_kappa = slip_for_force(chain.p, f_t)?;
        if (new_kappa - kappa).abs() < 1e-15 {
            kappa = new_kappa;
            break;
        }
        kappa = new_kappa;
    }
    Ok((v, a, kappa))
}

/// Cruise speed at slip κ: accel(v) = 0, decreasing in v; bisection.
fn cruise_speed(chain: &Chain, kappa: f64, gear: u32) -> Result<f64, ParamError> {
    let t_f = chain.t_f;
    let (mut lo, mut hi) = (0.0_f64, 150.0_f64);
    if chain.accel(hi, kappa) > 0.0 {
        return Err(ParamError::new("scenario.initial_speed_mps", format!(
            "no steady cruise exists for {t_f} Nm in gear {gear} (resistance too small); set an initial speed")));
    }
    if chain.accel(lo, kappa) < 0.0 {
        return Err(ParamError::new("scenario.initial_speed_mps", format!(
            "{t_f} Nm in gear {gear} cannot hold the car at rest on this gradient; set an initial speed")));
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chain.accel(mid, kappa) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    Ok(0.5 * (lo + hi))
}

/// Driveshaft twist θ_rel [rad] carrying torque `t_d` [Nm]: across the
/// lash, then the spring.
fn shaft_twist_for(p: &DrivelineParams, t_d: f64) -> f64 {
    let half_lash = if p.model.backlash == Switch::On {
        0.5 * p.driveshaft.backlash_rad
    } else {
        0.0
    };
    if t_d > 0.0 {
        half_lash + t_d / p.driveshaft.stiffness_nm_per_rad
    } else if t_d < 0.0 {
        -half_lash + t_d / p.driveshaft.stiffness_nm_per_rad
    } else {
        0.0
    }
}

/// Damper twist and bristle deflection [rad] of a stuck friction clutch
/// passing `t_c` [Nm] through the damper and `t_fric` [Nm] through the
/// interface; none for a rigid clutch. The clutch must hold `t_fric`.
fn clutch_preload(
    p: &DrivelineParams,
    op: &OperatingPoint,
    t_c: f64,
    t_fric: f64,
) -> Result<(f64, f64), ParamError> {
    if p.model.clutch == ClutchModel::Rigid {
        return Ok((0.0, 0.0));
    }
    let capacity = p.clutch.mu_stick * op.clamp_force_n * p.clutch_torque_per_mu_n();
    if t_fric.abs() >= capacity {
        return Err(ParamError::new(
            "scenario.initial_engine_torque",
            format!(
                "the clutch must transmit {:.1} Nm but can hold only {:.1} Nm at {} N",
                t_fric.abs(),
                capacity,
                op.clamp_force_n
            ),
        ));
    }
    Ok((
        damper_twist_for(p, t_c),
        t_fric / capacity * p.clutch.stick_deflection_rad,
    ))
}
