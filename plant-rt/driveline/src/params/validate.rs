//! [`DrivelineParams::validate`]: each scalar's own bound, section by
//! section, then the checks that relate values (friction, damper stages,
//! the engine envelope, axle load, gears, the integration step).

use super::{ClutchModel, DrivelineParams, ParamError};

impl DrivelineParams {
    /// Reject physically impossible values, naming the key.
    pub fn validate(&self) -> Result<(), ParamError> {
        // Each value on its own first, then how values relate: with several
        // problems the first one found is the one reported, so the order of
        // the checks is part of the behaviour.
        for (key, value, bound) in self.value_bounds() {
            bound.check(key, value)?;
        }
        self.validate_clutch_friction()?;
        self.validate_damper_stages()?;
        self.validate_engine()?;
        self.validate_axle_load()?;
        self.validate_gear_ratios()?;
        self.validate_sim_step()?;
        Ok(())
    }
}

/// One value's own range: its key, the value, the bound it must meet.
type ValueBound = (&'static str, f64, Bound);

impl DrivelineParams {
    /// Every scalar parameter with its bound, section by section in the
    /// file's order (the rigid-clutch inertias last).
    fn value_bounds(&self) -> impl Iterator<Item = ValueBound> {
        self.engine_bounds()
            .into_iter()
            .chain(self.clutch_bounds())
            .chain(self.damper_bounds())
            .chain(self.transmission_bounds())
            .chain(self.driveshaft_bounds())
            .chain(self.wheel_bounds())
            .chain(self.tire_bounds())
            .chain(self.vehicle_bounds())
            .chain(self.sim_bounds())
            .chain(self.lumped_inertia_bounds())
    }

    /// `[engine]`: the flywheel (the envelope is [`Self::validate_engine`]'s).
    fn engine_bounds(&self) -> [ValueBound; 1] {
        [(
            "engine.flywheel_inertia_kg_m2",
            self.engine.flywheel_inertia_kg_m2,
            Bound::Positive,
        )]
    }

    /// `[clutch]`: geometry and friction (the disc inertia is in
    /// [`Self::lumped_inertia_bounds`]).
    fn clutch_bounds(&self) -> [ValueBound; 9] {
        let c = &self.clutch;
        [
            ("clutch.radius_m", c.radius_m, Bound::Positive),
            ("clutch.faces", c.faces as f64, Bound::Positive),
            (
                "clutch.nominal_clamp_force_n",
                c.nominal_clamp_force_n,
                Bound::Positive,
            ),
            ("clutch.mu_slip", c.mu_slip, Bound::Positive),
            ("clutch.mu_stick", c.mu_stick, Bound::Positive),
            (
                "clutch.stribeck_speed_rad_s",
                c.stribeck_speed_rad_s,
                Bound::Positive,
            ),
            (
                "clutch.mu_viscous_s_per_rad",
                c.mu_viscous_s_per_rad,
                Bound::NonNegative,
            ),
            (
                "clutch.stick_deflection_rad",
                c.stick_deflection_rad,
                Bound::Positive,
            ),
            (
                "clutch.stick_damping_ratio",
                c.stick_damping_ratio,
                Bound::NonNegative,
            ),
        ]
    }

    /// `[damper]`: both spring stages, the stop and the damping.
    fn damper_bounds(&self) -> [ValueBound; 6] {
        let d = &self.damper;
        [
            (
                "damper.stiffness1_nm_per_rad",
                d.stiffness1_nm_per_rad,
                Bound::Positive,
            ),
            (
                "damper.stiffness2_nm_per_rad",
                d.stiffness2_nm_per_rad,
                Bound::Positive,
            ),
            (
                "damper.stage1_limit_rad",
                d.stage1_limit_rad,
                Bound::Positive,
            ),
            ("damper.stop_angle_rad", d.stop_angle_rad, Bound::Positive),
            (
                "damper.stop_stiffness_nm_per_rad",
                d.stop_stiffness_nm_per_rad,
                Bound::Positive,
            ),
            (
                "damper.damping_nm_s_per_rad",
                d.damping_nm_s_per_rad,
                Bound::NonNegative,
            ),
        ]
    }

    /// `[transmission]`: the damping (the ratios are
    /// [`Self::validate_gear_ratios`]'s, the inertia is lumped).
    fn transmission_bounds(&self) -> [ValueBound; 1] {
        [(
            "transmission.damping_nm_s_per_rad",
            self.transmission.damping_nm_s_per_rad,
            Bound::NonNegative,
        )]
    }

    /// `[driveshaft]`: spring, damping and lash.
    fn driveshaft_bounds(&self) -> [ValueBound; 3] {
        let s = &self.driveshaft;
        [
            (
                "driveshaft.stiffness_nm_per_rad",
                s.stiffness_nm_per_rad,
                Bound::Positive,
            ),
            (
                "driveshaft.damping_nm_s_per_rad",
                s.damping_nm_s_per_rad,
                Bound::NonNegative,
            ),
            (
                "driveshaft.backlash_rad",
                s.backlash_rad,
                Bound::NonNegative,
            ),
        ]
    }

    /// `[wheel]`: inertia and rolling radius.
    fn wheel_bounds(&self) -> [ValueBound; 2] {
        [
            (
                "wheel.inertia_kg_m2",
                self.wheel.inertia_kg_m2,
                Bound::Positive,
            ),
            ("wheel.radius_m", self.wheel.radius_m, Bound::Positive),
        ]
    }

    /// `[tire]`: the magic formula (E may be negative) and the relaxation.
    fn tire_bounds(&self) -> [ValueBound; 5] {
        let t = &self.tire;
        [
            ("tire.pacejka_b", t.pacejka_b, Bound::Positive),
            ("tire.pacejka_c", t.pacejka_c, Bound::Positive),
            ("tire.pacejka_d", t.pacejka_d, Bound::Positive),
            ("tire.pacejka_e", t.pacejka_e, Bound::Finite),
            (
                "tire.relaxation_length_m",
                t.relaxation_length_m,
                Bound::Positive,
            ),
        ]
    }

    /// `[vehicle]`: mass and road loads (the axle load fraction is
    /// [`Self::validate_axle_load`]'s).
    fn vehicle_bounds(&self) -> [ValueBound; 7] {
        let v = &self.vehicle;
        [
            ("vehicle.mass_kg", v.mass_kg, Bound::Positive),
            (
                "vehicle.frontal_area_m2",
                v.frontal_area_m2,
                Bound::NonNegative,
            ),
            (
                "vehicle.drag_coefficient",
                v.drag_coefficient,
                Bound::NonNegative,
            ),
            (
                "vehicle.rolling_resistance",
                v.rolling_resistance,
                Bound::NonNegative,
            ),
            (
                "vehicle.air_density_kg_m3",
                v.air_density_kg_m3,
                Bound::NonNegative,
            ),
            ("vehicle.gravity_mps2", v.gravity_mps2, Bound::Positive),
            (
                "vehicle.rolling_speed_threshold_mps",
                v.rolling_speed_threshold_mps,
                Bound::Positive,
            ),
        ]
    }

    /// `[sim]`: both steps (how they relate is [`Self::validate_sim_step`]'s).
    fn sim_bounds(&self) -> [ValueBound; 2] {
        [
            ("sim.step_s", self.sim.step_s, Bound::Positive),
            ("sim.tick_s", self.sim.tick_s, Bound::Positive),
        ]
    }

    /// The disc and transmission inertias, which a rigid clutch lumps into
    /// the engine side: zero is allowed there (the section 2.6 model
    /// neglects them).
    fn lumped_inertia_bounds(&self) -> [ValueBound; 2] {
        let inertia_bound = if self.model.clutch == ClutchModel::Rigid {
            Bound::NonNegative
        } else {
            Bound::Positive
        };
        [
            (
                "clutch.disc_inertia_kg_m2",
                self.clutch.disc_inertia_kg_m2,
                inertia_bound,
            ),
            (
                "transmission.inertia_kg_m2",
                self.transmission.inertia_kg_m2,
                inertia_bound,
            ),
        ]
    }

    /// Stiction is at least the sliding friction (eq. 3 falls from one to
    /// the other).
    fn validate_clutch_friction(&self) -> Result<(), ParamError> {
        if self.clutch.mu_stick < self.clutch.mu_slip {
            return Err(ParamError::new(
                "clutch.mu_stick",
                format!(
                    "must be >= clutch.mu_slip ({}), got {}",
                    self.clutch.mu_slip, self.clutch.mu_stick
                ),
            ));
        }
        Ok(())
    }

    /// The stop comes after the first spring stage.
    fn validate_damper_stages(&self) -> Result<(), ParamError> {
        if self.damper.stop_angle_rad <= self.damper.stage1_limit_rad {
            return Err(ParamError::new(
                "damper.stop_angle_rad",
                format!(
                    "must exceed damper.stage1_limit_rad ({}), got {}",
                    self.damper.stage1_limit_rad, self.damper.stop_angle_rad
                ),
            ));
        }
        Ok(())
    }

    /// The driven axle carries some of the weight, at most all of it.
    fn validate_axle_load(&self) -> Result<(), ParamError> {
        let f = self.vehicle.driven_axle_load_fraction;
        if !(f > 0.0 && f <= 1.0) {
            return Err(ParamError::new(
                "vehicle.driven_axle_load_fraction",
                format!("must be in (0, 1], got {f}"),
            ));
        }
        Ok(())
    }

    /// Five gears, each a positive ratio.
    fn validate_gear_ratios(&self) -> Result<(), ParamError> {
        if self.transmission.gear_ratios.len() != 5 {
            return Err(ParamError::new(
                "transmission.gear_ratios",
                format!(
                    "must list 5 gears, got {}",
                    self.transmission.gear_ratios.len()
                ),
            ));
        }
        for (i, &r) in self.transmission.gear_ratios.iter().enumerate() {
            if !(r.is_finite() && r > 0.0) {
                return Err(ParamError::new(
                    format!("transmission.gear_ratios[{i}]"),
                    format!("must be > 0, got {r}"),
                ));
            }
        }
        Ok(())
    }

    /// The integration step fits the tick a whole number of times and is
    /// small enough for the explicit RK4 on the stiff chain.
    fn validate_sim_step(&self) -> Result<(), ParamError> {
        if self.sim.step_s > self.sim.tick_s {
            return Err(ParamError::new(
                "sim.step_s",
                format!(
                    "must not exceed sim.tick_s ({} s), got {} s",
                    self.sim.tick_s, self.sim.step_s
                ),
            ));
        }
        let substeps = self.sim.tick_s / self.sim.step_s;
        if (substeps - substeps.round()).abs() > 1e-6 {
            return Err(ParamError::new(
                "sim.step_s",
                format!(
                    "must divide sim.tick_s ({} s) into whole steps, got {} s",
                    self.sim.tick_s, self.sim.step_s
                ),
            ));
        }
        if self.sim.step_s > 5e-4 {
            return Err(ParamError::new("sim.step_s", format!(
                "must be <= 5e-4 s for a stable explicit integration of the stiff chain, got {} s", self.sim.step_s)));
        }
        Ok(())
    }
}

impl DrivelineParams {
    /// The engine envelope: idle below the fuel cut, both torque curves
    /// sorted by rpm, full load positive, motoring not.
    fn validate_engine(&self) -> Result<(), ParamError> {
        let e = &self.engine;
        Bound::Positive.check("engine.idle_speed_rpm", e.idle_speed_rpm)?;
        Bound::NonNegative.check(
            "engine.idle_governor_gain_nm_per_rad_s",
            e.idle_governor_gain_nm_per_rad_s,
        )?;
        Bound::Positive.check("engine.rev_limit_band_rpm", e.rev_limit_band_rpm)?;
        Bound::Positive.check("engine.rev_limit_rpm", e.rev_limit_rpm)?;
        if e.rev_limit_rpm - e.rev_limit_band_rpm <= e.idle_speed_rpm {
            return Err(ParamError::new(
                "engine.rev_limit_rpm",
                format!(
                    "the fuel cut ({} rpm minus the {} rpm band) must start above idle ({} rpm)",
                    e.rev_limit_rpm, e.rev_limit_band_rpm, e.idle_speed_rpm
                ),
            ));
        }
        for (key, curve) in [
            ("engine.full_load_torque_nm", &e.full_load_torque_nm),
            ("engine.motoring_torque_nm", &e.motoring_torque_nm),
        ] {
            if curve.is_empty() {
                return Err(ParamError::new(
                    key,
                    "must list at least one [rpm, Nm] point",
                ));
            }
            for (i, w) in curve.iter().enumerate() {
                if !(w[0].is_finite() && w[1].is_finite() && w[0] >= 0.0) {
                    return Err(ParamError::new(
                        format!("{key}[{i}]"),
                        format!("must be [rpm >= 0, finite Nm], got {w:?}"),
                    ));
                }
                if i > 0 && w[0] <= curve[i - 1][0] {
                    return Err(ParamError::new(
                        format!("{key}[{i}]"),
                        format!("rpm must increase, got {} after {}", w[0], curve[i - 1][0]),
                    ));
                }
            }
        }
        for (i, w) in e.full_load_torque_nm.iter().enumerate() {
            if w[1] <= 0.0 {
                return Err(ParamError::new(
                    format!("engine.full_load_torque_nm[{i}]"),
                    format!("must be > 0 Nm, got {}", w[1]),
                ));
            }
        }
        for (i, w) in e.motoring_torque_nm.iter().enumerate() {
            if w[1] > 0.0 {
                return Err(ParamError::new(
                    format!("engine.motoring_torque_nm[{i}]"),
                    format!("must be <= 0 Nm, got {}", w[1]),
                ));
            }
        }
        Ok(())
    }
}

#[derive(Clone, Copy)]
enum Bound {
    Positive,
    NonNegative,
    Finite,
}

impl Bound {
    fn check(self, key: &str, v: f64) -> Result<(), ParamError> {
        let ok = v.is_finite()
            && match self {
                Bound::Positive => v > 0.0,
                Bound::NonNegative => v >= 0.0,
                Bound::Finite => true,
            };
        if ok {
            return Ok(());
        }
        let want = match self {
            Bound::Positive => "must be a finite number > 0",
            Bound::NonNegative => "must be a finite number >= 0",
            Bound::Finite => "must be a finite number",
        };
        Err(ParamError::new(key, format!("{want}, got {v}")))
    }
}
