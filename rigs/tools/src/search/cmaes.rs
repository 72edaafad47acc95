//! CMA-ES (Hansen, "The CMA Evolution Strategy: A Tutorial", 2016, with
//! the default parameters of its Table 1) on the unit cube, ask and tell.
//!
//! Pure numbers: no rig, no threads. The search ([`super::explore`]) asks
//! for a generation, runs it on its own threads with its own candidate
//! indices, and tells the margins back. (The `cmaes` crate runs the
//! objective inside its own `next()`, which would own the evaluation loop
//! the search needs for indices, partitions and stopping at the first
//! falsification.)
//!
//! Bounds: a sample outside [0, 1] is repaired (clamped) and the repaired
//! point is what is evaluated and told back, so the mean stays inside.

use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// The state of one CMA-ES run.
#[derive(Debug, Clone)]
pub struct Cmaes {
    n: usize,
    lambda: usize,
    weights: Vec<f64>,
    mu_eff: f64,
    c_c: f64,
    c_s: f64,
    c_1: f64,
    c_mu: f64,
    d_s: f64,
    chi_n: f64,
    mean: DVector<f64>,
    sigma: f64,
    cov: DMatrix<f64>,
    p_c: DVector<f64>,
    p_s: DVector<f64>,
    /// Eigenvectors and square roots of the eigenvalues of `cov`.
    b: DMatrix<f64>,
    d: DVector<f64>,
    generation: usize,
}

impl Cmaes {
    /// `lambda` samples per generation around `mean` (in [0, 1]^n) with
    /// step `sigma` (a share of the cube's side).
    pub fn new(mean: Vec<f64>, sigma: f64, lambda: usize) -> Cmaes {
        let n = mean.len().max(1);
        let lambda = lambda.max(2);
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| (mu as f64 + 0.5).ln() - (i as f64).ln())
            .collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let nf = n as f64;
        let c_c = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let c_s = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let c_1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let c_mu =
            (1.0 - c_1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        let d_s = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + c_s;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let mut m = DVector::from_vec(mean);
        if m.len() < n {
            m = DVector::from_element(n, 0.5);
        }
        Cmaes {
            n,
            lambda,
            weights,
            mu_eff,
            c_c,
            c_s,
            c_1,
            c_mu,
            d_s,
            chi_n,
            mean: m.map(|x| x.clamp(0.0, 1.0)),
            sigma,
            cov: DMatrix::identity(n, n),
            p_c: DVector::zeros(n),
            p_s: DVector::zeros(n),
            b: DMatrix::identity(n, n),
            d: DVector::from_element(n, 1.0),
            generation: 0,
        }
    }

    pub fn lambda(&self) -> usize {
        self.lambda
    }

    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    pub fn mean(&self) -> &[f64] {
        self.mean.as_slice()
    }

    /// One sample from the standard normal vector `z` (length n), repaired
    /// into the cube.
    pub fn sample(&self, z: &[f64]) -> Vec<f64> {
        let z = DVector::from_column_slice(&z[..self.n]);
        let y = &self.b * self.d.component_mul(&z);
        (&self.mean + y * self.sigma)
            .iter()
            .map(|x| x.clamp(0.0, 1.0))
            .collect()
    }

    /// Tells a generation: points (as sampled) and their values (smaller
    /// is better; NaN counts as worst).
    pub fn tell(&mut self, points: &[Vec<f64>], values: &[f64]) {
        let mut order: Vec<usize> = (0..points.len()).collect();
        let key = |v: f64| if v.is_nan() { f64::INFINITY } else { v };
        order.sort_by(|&a, &b| key(values[a]).total_cmp(&key(values[b])).then(a.cmp(&b)));
        let old = self.mean.clone();
        let ys: Vec<DVector<f64>> = order
            .iter()
            .take(self.weights.len())
            .map(|&i| (DVector::from_column_slice(&points[i]) - &old) / self.sigma)
            .collect();
        let y_w = ys
            .iter()
            .zip(&self.weights)
            .fold(DVector::zeros(self.n), |acc, (y, w)| acc + y * *w);
        self.mean = (&old + &y_w * self.sigma).map(|x| x.clamp(0.0, 1.0));
        // C^(-1/2) y_w = B D^-1 B^T y_w
        let inv_sqrt = &self.b * (self.b.transpose() * &y_w).component_div(&self.d);
        self.p_s = &self.p_s * (1.0 - self.c_s)
            + inv_sqrt * (self.c_s * (2.0 - self.c_s) * self.mu_eff).sqrt();
        self.generation += 1;
        let ps_norm = self.p_s.norm();
        let h_s = ps_norm / (1.0 - (1.0 - self.c_s).powi(2 * self.generation as i32)).sqrt()
            < (1.4 + 2.0 / (self.n as f64 + 1.0)) * self.chi_n;
        let h = if h_s { 1.0 } else { 0.0 };
        self.p_c = &self.p_c * (1.0 - self.c_c)
            + &y_w * (h * (self.c_c * (2.0 - self.c_c) * self.mu_eff).sqrt());
        let rank_mu = ys
            .iter()
            .zip(&self.weights)
            .fold(DMatrix::zeros(self.n, self.n), |acc, (y, w)| {
                acc + y * y.transpose() * *w
            });
        let keep = 1.0 - self.c_1 - self.c_mu + (1.0 - h) * self.c_1 * self.c_c * (2.0 - self.c_c);
        self.cov =
            &self.cov * keep + &self.p_c * self.p_c.transpose() * self.c_1 + rank_mu * self.c_mu;
        self.sigma *= ((self.c_s / self.d_s) * (ps_norm / self.chi_n - 1.0)).exp();
        // Cube side 1: a step wider than the cube explores nothing more.
        self.sigma = self.sigma.min(1.0);
        let sym = (&self.cov + self.cov.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym);
        self.b = eig.eigenvectors;
        self.d = eig.eigenvalues.map(|e| e.max(1e-20).sqrt());
    }

    /// Converged or degenerate: steps too small to move a knob, or a
    /// covariance too ill-conditioned to sample (time for a restart).
    pub fn stalled(&self, min_sigma: f64) -> bool {
        let max_d = self.d.max();
        let min_d = self.d.min();
        self.sigma * max_d < min_sigma || max_d / min_d > 1e7 || !self.sigma.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    fn run(f: &dyn Fn(&[f64]) -> f64, n: usize, generations: usize) -> (f64, Cmaes) {
        let mut es = Cmaes::new(vec![0.9; n], 0.3, 4 + (3.0 * (n as f64).ln()) as usize);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut best = f64::INFINITY;
        for _ in 0..generations {
            let points: Vec<Vec<f64>> = (0..es.lambda())
                .map(|_| {
                    let z: Vec<f64> = (0..n).map(|_| StandardNormal.sample(&mut rng)).collect();
                    es.sample(&z)
                })
                .collect();
            let values: Vec<f64> = points.iter().map(|p| f(p)).collect();
            best = values.iter().cloned().fold(best, f64::min);
            es.tell(&points, &values);
        }
        (best, es)
    }

    #[test]
    fn finds_the_minimum_of_a_shifted_sphere() {
        let target = [0.2, 0.7, 0.4, 0.55, 0.1];
        let f = |x: &[f64]| x.iter().zip(&target).map(|(a, b)| (a - b).powi(2)).sum();
        let (best, es) = run(&f, 5, 150);
        assert!(best < 1e-10, "{best}");
        for (m, t) in es.mean().iter().zip(&target) {
            assert!((m - t).abs() < 1e-4, "{:?}", es.mean());
        }
    }

    #[test]
    fn learns_an_ill_conditioned_valley() {
        // Rotated ellipsoid with condition 1e4 inside the cube: fixed-step
        // mutation crawls here, CMA learns the axis.
        let f = |x: &[f64]| {
            let (u, v) = (x[0] - 0.5 + x[1] - 0.5, x[0] - x[1]);
            u * u + 1e4 * v * v
        };
        let (best, _) = run(&f, 2, 200);
        assert!(best < 1e-8, "{best}");
    }

    #[test]
    fn minimum_on_the_boundary_is_reached_by_repair() {
        let f = |x: &[f64]| x.iter().map(|a| (a + 0.5).powi(2)).sum();
        let (best, es) = run(&f, 3, 80);
        assert!((best - 0.75).abs() < 1e-6, "{best}");
        assert!(es.mean().iter().all(|m| *m < 1e-3));
        assert!(es.stalled(1e-3) || es.sigma() < 0.1);
    }

    #[test]
    fn samples_stay_in_the_cube() {
        let es = Cmaes::new(vec![0.0, 1.0], 5.0, 8);
        for z in [[3.0, -3.0], [-10.0, 10.0], [0.0, 0.0]] {
            assert!(es.sample(&z).iter().all(|x| (0.0..=1.0).contains(x)));
        }
    }
}
