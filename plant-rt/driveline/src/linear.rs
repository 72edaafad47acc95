//! The simplified driveline of paper section 2.6 (eq. 29–31) in state-space
//! form, and what the controllers derive from it: the transfer functions
//! eq. 37–38, the steady-state gains eq. 39–40, the desired-acceleration law
//! eq. 41 and the shuffle mode. Everything is computed from the parameters.
//!
//! States: x1 = θ_f/n − θ_w (shaft twist) [rad], x2 = ω_w [rad/s],
//! x3 = ω_f [rad/s]; inputs u = [T_f, T_t] [Nm]; output y = ẋ2 = ω̇_w [rad/s²].

use nalgebra::{Matrix3, Matrix3x2, RowVector2, RowVector3, Vector2, Vector3};
use serde::Serialize;

use crate::params::{DrivelineParams, ParamError};

/// Rational transfer function num(s)/den(s), coefficients highest power first.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TransferFunction {
    pub num: Vec<f64>,
    pub den: Vec<f64>,
}

impl TransferFunction {
    /// Value at s = 0.
    pub fn dc_gain(&self) -> f64 {
        self.num.last().copied().unwrap_or(0.0) / self.den.last().copied().unwrap_or(f64::NAN)
    }
}

/// Section 2.6 model for one gear.
#[derive(Debug, Clone)]
pub struct SimplifiedModel {
    pub gear: u32,
    pub ratio: f64,
    /// I_c = 2·I_w + m·r_w² [kg·m²] (eq. 27).
    pub lumped_inertia_kg_m2: f64,
    pub wheel_radius_m: f64,
    pub a: Matrix3<f64>,
    pub b: Matrix3x2<f64>,
    /// y = c·x + d·u.
    pub c: RowVector3<f64>,
    pub d: RowVector2<f64>,
}

impl SimplifiedModel {
    /// Eq. 31 from the parameters.
    pub fn new(p: &DrivelineParams, gear: u32) -> Result<Self, ParamError> {
        let n = p.gear_ratio(gear)?;
        let ks = p.driveshaft.stiffness_nm_per_rad;
        let cs = p.driveshaft.damping_nm_s_per_rad;
        let i_f = p.engine.flywheel_inertia_kg_m2;
        let r = p.wheel.radius_m;
        let i_c = 2.0 * p.wheel.inertia_kg_m2 + p.vehicle.mass_kg * r * r;
        #[rustfmt::skip]
        let a = Matrix3::new(
            0.0,               -1.0,          1.0 / n,
            ks / i_c,          -cs / i_c,     cs / (n * i_c),
            -ks / (n * i_f),   cs / (n * i_f), -cs / (n * n * i_f),
        );
        #[rustfmt::skip]
        let b = Matrix3x2::new(
            0.0,        0.0,
            0.0,        -1.0 / i_c,
            1.0 / i_f,  0.0,
        );
        Ok(SimplifiedModel {
            gear,
            ratio: n,
            lumped_inertia_kg_m2: i_c,
            wheel_radius_m: r,
            c: a.row(1).into_owned(),
            d: b.row(1).into_owned(),
            a,
            b,
        })
    }

    /// Characteristic polynomial of A, [1, p2, p1, p0] (Faddeev–LeVerrier),
    /// and the matrices M_k with adj(sI − A) = M_0 s² + M_1 s + M_2.
    fn leverrier(&self) -> ([f64; 4], [Matrix3<f64>; 3]) {
        let id = Matrix3::<f64>::identity();
        let m0 = id;
        let c2 = -(self.a * m0).trace();
        let m1 = self.a * m0 + id * c2;
        let c1 = -(self.a * m1).trace() / 2.0;
        let m2 = self.a * m1 + id * c1;
        let c0 = -(self.a * m2).trace() / 3.0;
        ([1.0, c2, c1, c0], [m0, m1, m2])
    }

    /// y/u_j with the rigid-body pole at s = 0 cancelled (it cancels exactly:
    /// y is an acceleration), normalised to a monic second-order denominator.
    fn transfer(&self, input: usize) -> TransferFunction {
        let (charp, m) = self.leverrier();
        let b = self.b.column(input).into_owned();
        let d = self.d[input];
        // num(s) = c·adj(sI−A)·b + d·det(sI−A), a cubic.
        let mut num = [d * charp[0], 0.0, 0.0, 0.0];
        for k in 0..3 {
            num[k + 1] += (self.c * m[k] * b)[0] + d * charp[k + 1];
        }
        // Divide num and den by s (both have a root at 0: den's p0 = 0 since
        // the chain has a free rigid-body mode, num's constant term likewise).
        let den = vec![charp[0], charp[1], charp[2]];
        let mut num: Vec<f64> = num[..3].to_vec();
        while num.len() > 1
            && num[0].abs() < 1e-12 * num.iter().fold(0.0_f64, |m, v| m.max(v.abs()))
        {
            num.remove(0);
        }
        TransferFunction { num, den }
    }

    /// Eq. 37: y/T_f.
    pub fn tf_engine(&self) -> TransferFunction {
        self.transfer(0)
    }
    /// Eq. 38: y/T_t.
    pub fn tf_load(&self) -> TransferFunction {
        self.transfer(1)
    }
    /// Eq. 39 [rad/s² per Nm].
    pub fn dc_gain_engine(&self) -> f64 {
        self.tf_engine().dc_gain()
    }
    /// Eq. 40 [rad/s² per Nm].
    pub fn dc_gain_load(&self) -> f64 {
        self.tf_load().dc_gain()
    }

    /// Eq. 41: desired wheel angular acceleration for engine torque T_f and
    /// load torque T_t at the wheels [rad/s²].
    pub fn desired_wheel_accel(&self, engine_torque_nm: f64, load_torque_nm: f64) -> f64 {
        self.dc_gain_engine() * engine_torque_nm + self.dc_gain_load() * load_torque_nm
    }

    /// Undamped shuffle frequency ω_n = √a0 [rad/s] and damping ratio.
    pub fn shuffle_mode(&self) -> (f64, f64) {
        let den = self.tf_engine().den;
        let wn = den[2].sqrt();
        (wn, den[1] / (2.0 * wn))
    }

    /// Damped shuffle frequency [Hz].
    pub fn shuffle_freq_hz(&self) -> f64 {
        let (wn, zeta) = self.shuffle_mode();
        wn * (1.0 - zeta * zeta).max(0.0).sqrt() / (2.0 * std::f64::consts::PI)
    }

    /// Simulate y(t) for piecewise inputs from x(0) = x0 with RK4 at step `h` [s];
    /// returns y at each step (after the step).
    pub fn simulate(
        &self,
        x0: Vector3<f64>,
        h: f64,
        steps: usize,
        input: impl Fn(f64) -> Vector2<f64>,
    ) -> Vec<f64> {
        let f = |x: &Vector3<f64>, u: &Vector2<f64>| self.a * x + self.b * u;
        let mut x = x0;
        let mut out = Vec::with_capacity(steps);
        for k in 0..steps {
            let t = k as f64 * h;
            let u = input(t);
            let k1 = f(&x, &u);
            let k2 = f(&(x + k1 * (0.5 * h)), &u);
            let k3 = f(&(x + k2 * (0.5 * h)), &u);
            let k4 = f(&(x + k3 * h), &u);
            x += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
            out.push((self.c * x + self.d * input(t + h))[0]);
        }
        out
    }
}

/// What `rig model --json` prints (SPEC §13 keys).
#[derive(Debug, Clone, Serialize)]
pub struct ModelReport {
    pub gear: u32,
    pub ratio: f64,
    pub lumped_inertia_kg_m2: f64,
    pub tf_engine: TransferFunction,
    pub tf_load: TransferFunction,
    pub dc_gain_engine: f64,
    pub dc_gain_load: f64,
    pub shuffle_freq_hz: f64,
    pub shuffle_damping: f64,
    pub shuffle_natural_freq_hz: f64,
    pub a: [[f64; 3]; 3],
    pub b: [[f64; 2]; 3],
}

impl SimplifiedModel {
    #[allow(clippy::needless_range_loop)] // matrix entries by index, as in the paper's eq. 31
    pub fn report(&self) -> ModelReport {
        let (wn, zeta) = self.shuffle_mode();
        let mut a = [[0.0; 3]; 3];
        let mut b = [[0.0; 2]; 3];
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] = self.a[(i, j)];
            }
            for j in 0..2 {
                b[i][j] = self.b[(i, j)];
            }
        }
        ModelReport {
            gear: self.gear,
            ratio: self.ratio,
            lumped_inertia_kg_m2: self.lumped_inertia_kg_m2,
            tf_engine: self.tf_engine(),
            tf_load: self.tf_load(),
            dc_gain_engine: self.dc_gain_engine(),
            dc_gain_load: self.dc_gain_load(),
            shuffle_freq_hz: self.shuffle_freq_hz(),
            shuffle_damping: zeta,
            shuffle_natural_freq_hz: wn / (2.0 * std::f64::consts::PI),
            a,
            b,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(name: &str, got: f64, paper: f64, rel: f64) {
        let err = ((got - paper) / paper).abs();
        println!(
            "{name}: computed {got:.6}, paper {paper}, rel. diff {:.2} %",
            100.0 * err
        );
        assert!(err <= rel, "{name}: computed {got}, paper {paper}");
    }

    /// The paper's eq. 37–40 for 2nd gear, within 2 % per coefficient.
    /// Eq. 38 is printed as −(0.006927 s² − 0.06266 s − 4.47)/…, whose DC gain
    /// (+0.0065) contradicts eq. 40 (−0.0065) and physics (more load, less
    /// acceleration); we compare with −(0.006927 s² + 0.06266 s + 4.47)/…,
    /// the form consistent with eq. 40.
    #[test]
    fn gear2_matches_paper_eq_37_to_40() {
        let m = SimplifiedModel::new(&DrivelineParams::default(), 2).unwrap();
        let te = m.tf_engine();
        let tl = m.tf_load();
        assert_eq!(te.num.len(), 2);
        assert_eq!(tl.num.len(), 3);
        assert_eq!(te.den.len(), 3);
        close("a1", te.den[1], 9.67, 0.02);
        close("a0", te.den[2], 689.8, 0.02);
        close("b1", te.num[0], 0.4794, 0.02);
        close("b0", te.num[1], 34.2, 0.02);
        close("c2", tl.num[0], -0.006927, 0.02);
        close("c1", tl.num[1], -0.06266, 0.02);
        close("c0", tl.num[2], -4.47, 0.02);
        close("dc_engine", m.dc_gain_engine(), 0.0496, 0.02);
        close("dc_load", m.dc_gain_load(), -0.0065, 0.02);
    }

    #[test]
    fn dc_gains_equal_rigid_body_closed_form() {
        let p = DrivelineParams::default();
        for gear in 1..=5 {
            let m = SimplifiedModel::new(&p, gear).unwrap();
            let n = m.ratio;
            let total = m.lumped_inertia_kg_m2 + n * n * p.engine.flywheel_inertia_kg_m2;
            assert!((m.dc_gain_engine() - n / total).abs() < 1e-12 * (n / total));
            assert!((m.dc_gain_load() + 1.0 / total).abs() < 1e-12);
            // Shuffle frequency falls into the 1–10 Hz band the paper names.
            let f = m.shuffle_freq_hz();
            assert!(f > 1.0 && f < 10.0, "gear {gear}: {f} Hz");
        }
    }

    #[test]
    fn step_response_settles_at_dc_gain() {
        let m = SimplifiedModel::new(&DrivelineParams::default(), 2).unwrap();
        let y = m.simulate(Vector3::zeros(), 1e-3, 5000, |_| Vector2::new(80.0, 0.0));
        let last = *y.last().unwrap();
        assert!((last - 80.0 * m.dc_gain_engine()).abs() < 1e-6, "{last}");
    }
}
