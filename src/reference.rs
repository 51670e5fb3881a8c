//! Reference problems with known answers, shared by unit tests, integration tests and
//! benches: each comes with its analytic solution, published values or event times.

use nalgebra::DMatrixViewMut;

use crate::ode::{CallbackResult, OdeSystem};

/// `y' = -λ y`: `y(t) = y0 e^{-λ t}`.
#[derive(Debug, Clone, Copy)]
pub struct Decay {
    /// Rate λ.
    pub lambda: f64,
}

impl Decay {
    /// The exact solution from `y0` at `t`.
    pub fn exact(&self, y0: f64, t: f64) -> f64 {
        y0 * (-self.lambda * t).exp()
    }
}

impl OdeSystem for Decay {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = -self.lambda * y[0];
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 0)] = -self.lambda;
        Ok(())
    }
}

/// `x'' = -ω² x` as `(x, v)`: `x(t) = x0 cos ωt + v0/ω sin ωt`.
#[derive(Debug, Clone, Copy)]
pub struct Oscillator {
    /// Angular frequency ω.
    pub omega: f64,
}

impl Oscillator {
    /// The exact state from `(x0, v0)` at `t`.
    pub fn exact(&self, y0: [f64; 2], t: f64) -> [f64; 2] {
        let (w, (s, c)) = (self.omega, (self.omega * t).sin_cos());
        [y0[0] * c + y0[1] / w * s, -y0[0] * w * s + y0[1] * c]
    }
}

impl OdeSystem for Oscillator {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = y[1];
        dy[1] = -self.omega * self.omega * y[0];
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 1)] = 1.0;
        j[(1, 0)] = -self.omega * self.omega;
        Ok(())
    }
}

/// The restricted three-body problem on Arenstorf's periodic orbit, Hairer–Nørsett–Wanner
/// *Solving ODEs I*, Sec. II.0, Eq. (0.1), the classic DOPRI5 demonstration.
#[derive(Debug, Clone, Copy, Default)]
pub struct Arenstorf;

impl Arenstorf {
    /// μ, the Moon's mass ratio.
    pub const MU: f64 = 0.012277471;
    /// Initial state `(y1, y2, y1', y2')`, with the digits Hairer publishes.
    #[allow(clippy::excessive_precision)]
    pub const Y0: [f64; 4] = [0.994, 0.0, 0.0, -2.00158510637908252240537862224];
    /// The orbit's period, with the digits Hairer publishes.
    #[allow(clippy::excessive_precision)]
    pub const PERIOD: f64 = 17.0652165601579625588917206249;
}

impl OdeSystem for Arenstorf {
    fn dim(&self) -> usize {
        4
    }
    fn rhs(&mut self, _t: f64, y: &[f64], f: &mut [f64]) -> CallbackResult {
        let (mu, mu1) = (Self::MU, 1.0 - Self::MU);
        let d1 = ((y[0] + mu).powi(2) + y[1] * y[1]).powf(1.5);
        let d2 = ((y[0] - mu1).powi(2) + y[1] * y[1]).powf(1.5);
        f[0] = y[2];
        f[1] = y[3];
        f[2] = y[0] + 2.0 * y[3] - mu1 * (y[0] + mu) / d1 - mu * (y[0] - mu1) / d2;
        f[3] = y[1] - 2.0 * y[2] - mu1 * y[1] / d1 - mu * y[1] / d2;
        Ok(())
    }
}

/// A ball dropped from height `h0` under gravity `g`: `(height, velocity)`, with one root
/// function, the height. Without bounces it hits the ground at `sqrt(2 h0 / g)`.
#[derive(Debug, Clone, Copy)]
pub struct FallingBall {
    /// Gravity.
    pub g: f64,
}

impl FallingBall {
    /// Time of the first impact from rest at height `h0`.
    pub fn impact_time(&self, h0: f64) -> f64 {
        (2.0 * h0 / self.g).sqrt()
    }

    /// Times of the first `n` impacts, bouncing with restitution `e` (velocity reversed and
    /// scaled by `e` at each impact), from rest at `h0`.
    pub fn bounce_times(&self, h0: f64, e: f64, n: usize) -> Vec<f64> {
        let t1 = self.impact_time(h0);
        let v1 = self.g * t1;
        let mut times = vec![t1];
        let mut v = v1;
        while times.len() < n {
            v *= e;
            times.push(times.last().copied().unwrap_or(0.0) + 2.0 * v / self.g);
        }
        times
    }
}

impl OdeSystem for FallingBall {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = y[1];
        dy[1] = -self.g;
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 1)] = 1.0;
        Ok(())
    }
    fn num_roots(&self) -> usize {
        1
    }
    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        g[0] = y[0];
        Ok(())
    }
}

/// `y' = rate`, `y(0) = 0`, with root functions `y - level_k`: crossings at `level_k / rate`.
/// With a large step bound, several thresholds fall inside one step.
#[derive(Debug, Clone)]
pub struct Ramp {
    /// Slope.
    pub rate: f64,
    /// Thresholds.
    pub levels: Vec<f64>,
}

impl OdeSystem for Ramp {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, _y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = self.rate;
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        _j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        Ok(())
    }
    fn num_roots(&self) -> usize {
        self.levels.len()
    }
    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        for (gk, level) in g.iter_mut().zip(&self.levels) {
            *gk = y[0] - level;
        }
        Ok(())
    }
}

/// `(x, v)` of an oscillator with root function `x - level`: with `level` just below the
/// amplitude, `x` crosses it twice within a short interval around each maximum.
#[derive(Debug, Clone, Copy)]
pub struct GrazingOscillator {
    /// Threshold, a little below the amplitude 1 (`x(t) = cos t`).
    pub level: f64,
}

impl OdeSystem for GrazingOscillator {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = y[1];
        dy[1] = -y[0];
        Ok(())
    }
    fn num_roots(&self) -> usize {
        1
    }
    fn roots(&mut self, _t: f64, y: &[f64], g: &mut [f64]) -> CallbackResult {
        g[0] = y[0] - self.level;
        Ok(())
    }
}

/// Van der Pol's equation in the stiff scaled form of Hairer–Wanner (*Solving ODEs II*,
/// Sec. IV.10) and the Bari IVP test set (Mazzia–Magherini, problem VDPOL):
/// `y1' = y2`, `y2' = ((1 − y1²) y2 − y1) / ε` on `[0, 2]`, `y(0) = (2, 0)`.
#[derive(Debug, Clone, Copy)]
pub struct VanDerPol {
    /// ε (1e-6 in the test set; μ = 1/√ε = 1000).
    pub epsilon: f64,
}

impl VanDerPol {
    /// The test set's start.
    pub const Y0: [f64; 2] = [2.0, 0.0];
    /// The test set's end of the interval.
    pub const T_END: f64 = 2.0;
    /// The test set's reference solution at `T_END` for ε = 1e-6 (RADAU in quadruple
    /// precision, rtol = atol = 1.1e-18).
    #[allow(clippy::excessive_precision)]
    pub const REFERENCE: [f64; 2] = [0.1706167732170483e1, -0.8928097010247975e0];
}

impl OdeSystem for VanDerPol {
    fn dim(&self) -> usize {
        2
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = y[1];
        dy[1] = ((1.0 - y[0] * y[0]) * y[1] - y[0]) / self.epsilon;
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 1)] = 1.0;
        j[(1, 0)] = (-2.0 * y[0] * y[1] - 1.0) / self.epsilon;
        j[(1, 1)] = (1.0 - y[0] * y[0]) / self.epsilon;
        Ok(())
    }
    /// Autonomous: ∂f/∂t = 0 (left as zeroed).
    fn has_time_derivative(&self) -> bool {
        true
    }
    fn time_derivative(&mut self, _: f64, _: &[f64], _: &[f64], _: &mut [f64]) -> CallbackResult {
        Ok(())
    }
}

/// Robertson's chemical kinetics (problem ROBER of the Bari IVP test set; Hairer–Wanner II,
/// Sec. IV.10): `y1' = −0.04 y1 + 1e4 y2 y3`, `y3' = 3e7 y2²`, `y2'` the balance, from
/// `(1, 0, 0)`. Mass `y1 + y2 + y3 = 1` is conserved.
#[derive(Debug, Clone, Copy, Default)]
pub struct Robertson;

impl Robertson {
    /// The start.
    pub const Y0: [f64; 3] = [1.0, 0.0, 0.0];
    /// The test set's end of the interval.
    pub const T_END: f64 = 1e11;
    /// The test set's reference solution at `T_END`.
    #[allow(clippy::excessive_precision)]
    pub const REFERENCE: [f64; 3] = [
        0.2083340149701255e-07,
        0.8333360770334713e-13,
        0.9999999791665050e+00,
    ];
}

impl OdeSystem for Robertson {
    fn dim(&self) -> usize {
        3
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        let (slow, fast) = (0.04 * y[0], 1e4 * y[1] * y[2]);
        let third = 3e7 * y[1] * y[1];
        dy[0] = -slow + fast;
        dy[1] = slow - fast - third;
        dy[2] = third;
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 0)] = -0.04;
        j[(0, 1)] = 1e4 * y[2];
        j[(0, 2)] = 1e4 * y[1];
        j[(1, 0)] = 0.04;
        j[(1, 1)] = -1e4 * y[2] - 6e7 * y[1];
        j[(1, 2)] = -1e4 * y[1];
        j[(2, 1)] = 6e7 * y[1];
        Ok(())
    }
    /// Autonomous: ∂f/∂t = 0 (left as zeroed).
    fn has_time_derivative(&self) -> bool {
        true
    }
    fn time_derivative(&mut self, _: f64, _: &[f64], _: &[f64], _: &mut [f64]) -> CallbackResult {
        Ok(())
    }
}

/// A non-autonomous linear problem with a known solution: `y' = λ (y − sin t) + cos t`
/// (Prothero–Robinson), `y(t) = sin t` from `y(0) = 0` for any λ; λ ≪ 0 makes it stiff
/// without changing the solution. ∂f/∂t = −λ cos t − sin t.
#[derive(Debug, Clone, Copy)]
pub struct ProtheroRobinson {
    /// λ (negative).
    pub lambda: f64,
}

impl OdeSystem for ProtheroRobinson {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = self.lambda * (y[0] - t.sin()) + t.cos();
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        true
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 0)] = self.lambda;
        Ok(())
    }
    fn has_time_derivative(&self) -> bool {
        true
    }
    fn time_derivative(
        &mut self,
        t: f64,
        _y: &[f64],
        _fy: &[f64],
        dfdt: &mut [f64],
    ) -> CallbackResult {
        dfdt[0] = -self.lambda * t.cos() - t.sin();
        Ok(())
    }
}

/// `y' = -λ y` with three quadratures: `Q0' = y`, `Q1' = cos ωt` and `Q2' = t y`, from
/// `Q(0) = 0`. The second integrand depends on t alone, the third on both t and y, so a
/// Rosenbrock method needs ∂g/∂t as well as ∂g/∂y; with `derivatives` false the problem
/// offers neither (nor ∂f/∂y, ∂f/∂t) and a backend takes difference quotients.
#[derive(Debug, Clone, Copy)]
pub struct DecayBooks {
    /// Rate λ of the decay.
    pub lambda: f64,
    /// Angular frequency ω of the second integrand.
    pub omega: f64,
    /// Whether the analytic derivatives are offered.
    pub derivatives: bool,
}

impl DecayBooks {
    /// The exact state and quadratures from `y(0) = y0`, `Q(0) = 0`, at `t`.
    pub fn exact(&self, y0: f64, t: f64) -> [f64; 4] {
        let (l, w) = (self.lambda, self.omega);
        let e = (-l * t).exp();
        [
            y0 * e,
            y0 * (1.0 - e) / l,
            (w * t).sin() / w,
            y0 * (1.0 / (l * l) - e * (t / l + 1.0 / (l * l))),
        ]
    }
}

impl OdeSystem for DecayBooks {
    fn dim(&self) -> usize {
        1
    }
    fn rhs(&mut self, _t: f64, y: &[f64], dy: &mut [f64]) -> CallbackResult {
        dy[0] = -self.lambda * y[0];
        Ok(())
    }
    fn has_jacobian(&self) -> bool {
        self.derivatives
    }
    fn jacobian(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 0)] = -self.lambda;
        Ok(())
    }
    fn has_time_derivative(&self) -> bool {
        self.derivatives
    }
    fn time_derivative(
        &mut self,
        _t: f64,
        _y: &[f64],
        _fy: &[f64],
        _dfdt: &mut [f64],
    ) -> CallbackResult {
        Ok(())
    }
    fn num_quadratures(&self) -> usize {
        3
    }
    fn quadrature_rhs(&mut self, t: f64, y: &[f64], dq: &mut [f64]) -> CallbackResult {
        dq[0] = y[0];
        dq[1] = (self.omega * t).cos();
        dq[2] = t * y[0];
        Ok(())
    }
    fn has_quadrature_jacobian(&self) -> bool {
        self.derivatives
    }
    fn quadrature_jacobian(
        &mut self,
        t: f64,
        _y: &[f64],
        mut j: DMatrixViewMut<'_, f64>,
    ) -> CallbackResult {
        j[(0, 0)] = 1.0;
        j[(2, 0)] = t;
        Ok(())
    }
    fn has_quadrature_time_derivative(&self) -> bool {
        self.derivatives
    }
    fn quadrature_time_derivative(
        &mut self,
        t: f64,
        y: &[f64],
        dgdt: &mut [f64],
    ) -> CallbackResult {
        dgdt[1] = -self.omega * (self.omega * t).sin();
        dgdt[2] = y[0];
        Ok(())
    }
}
