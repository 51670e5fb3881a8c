//! The Rodas5P coefficients, in the W-transformed form the step uses.
//!
//! Source: G. Steinebach, "Construction of Rosenbrock–Wanner method Rodas5P and numerical
//! benchmarks within the Julia Differential Equations package", BIT Numer. Math. 63, 27
//! (2023); the coefficients as OrdinaryDiffEq.jl ships them (`RODAS5PA`, `RODAS5PC`,
//! `RODAS5Pc`, `RODAS5Pd`, `RODAS5PH` and `Rodas5PTableau` in
//! `lib/OrdinaryDiffEqRosenbrock/src/rosenbrock_tableaus.jl`).
//!
//! With `u_i` the transformed stage increments, one step from `(t, y)` with step `h` and
//! `W = I/(hγ) − J` solves, for i = 1..8,
//!
//! ```text
//! W u_i = f(t + c_i h, y + Σ_{j<i} a_ij u_j) + Σ_{j<i} (C_ij / h) u_j + h d_i ∂f/∂t
//! ```
//!
//! and takes `y1 = y + Σ_{j<8} a_8j u_j + u_8` (stiffly accurate: the last stage point plus
//! `u_8`); the embedded solution is the last stage point itself, so `u_8` is the error
//! estimate. The dense output is
//! `y(θ) = (1−θ) y + θ (y1 + (1−θ)(k_1 + θ (k_2 + θ k_3)))` with `k_r = Σ_i H_ri u_i`.
//!
//! In Hairer–Wanner's form (`k_i = h f(y + Σ α_ij k_j) + h J Σ γ_ij k_j`, `y1 = y + Σ b_i k_i`)
//! these are `Γ = (diag(1/γ) − C)⁻¹`, `α = A Γ`, `b = m Γ`: the tests below recover that
//! form and check the order conditions on it.

/// Number of stages.
pub const STAGES: usize = 8;

/// The diagonal γ of Γ.
pub const GAMMA: f64 = 0.21193756319429014;

/// Stage-point coefficients `a_ij` (row i uses the first i entries).
#[rustfmt::skip]
pub const A: [[f64; STAGES]; STAGES] = [
    [0.0; STAGES],
    [3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.849394379747939, 0.45842242204463923, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-6.954028509809101, 2.489845061869568, -10.358996098473584, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.8029986275628964, 0.5072464736228206, -0.3988312541770524, -0.04721187230404641, 0.0, 0.0, 0.0, 0.0],
    [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256, 0.030198172008377946, 0.0, 0.0, 0.0],
    [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256, 0.030198172008377946, 1.0, 0.0, 0.0],
    [-7.502846399306121, 2.561846144803919, -11.627539656261098, -0.18268767659942256, 0.030198172008377946, 1.0, 1.0, 0.0],
];

/// Coupling coefficients `C_ij` of the earlier increments (row i uses the first i entries).
#[rustfmt::skip]
pub const C: [[f64; STAGES]; STAGES] = [
    [0.0; STAGES],
    [-14.155112264123755, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [-17.97296035885952, -2.859693295451294, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [147.12150275711716, -1.41221402718213, 71.68940251302358, 0.0, 0.0, 0.0, 0.0, 0.0],
    [165.43517024871676, -0.4592823456491126, 42.90938336958603, -5.961986721573306, 0.0, 0.0, 0.0, 0.0],
    [24.854864614690072, -3.0009227002832186, 47.4931110020768, 5.5814197821558125, -0.6610691825249471, 0.0, 0.0, 0.0],
    [30.91273214028599, -3.1208243349937974, 77.79954646070892, 34.28646028294783, -19.097331116725623, -28.087943162872662, 0.0, 0.0],
    [37.80277123390563, -3.2571969029072276, 112.26918849496327, 66.9347231244047, -40.06618937091002, -54.66780262877968, -9.48861652309627, 0.0],
];

/// Nodes `c_i`: stage i is evaluated at `t + c_i h`.
pub const NODES: [f64; STAGES] = [
    0.0,
    0.6358126895828704,
    0.4095798393397535,
    0.9769306725060716,
    0.4288403609558664,
    1.0,
    1.0,
    1.0,
];

/// Time-derivative coefficients `d_i` (row sums of Γ).
pub const D: [f64; STAGES] = [
    0.21193756319429014,
    -0.42387512638858027,
    -0.3384627126235924,
    1.8046452872882734,
    2.325825639765069,
    0.0,
    0.0,
    0.0,
];

/// Dense-output coefficients `H_ri`.
#[rustfmt::skip]
pub const H: [[f64; STAGES]; 3] = [
    [25.948786856663858, -2.5579724845846235, 10.433815404888879, -2.3679251022685204, 0.524948541321073, 1.1241088310450404, 0.4272876194431874, -0.17202221070155493],
    [-9.91568850695171, -0.9689944594115154, 3.0438037242978453, -24.495224566215796, 20.176138334709044, 15.98066361424651, -6.789040303419874, -6.710236069923372],
    [11.419903575922262, 2.8879645146136994, 72.92137995996029, 80.12511834622643, -52.072871366152654, -59.78993625266729, -0.15582684282751913, 4.883087185713722],
];

/// The quadratures' formulas. Nothing depends on a quadrature, so its rows of the stage
/// equations are explicit: `u_i^Q = hγ (z_i + Σ_{j<i} (C_ij/h) u_j^Q)` with
/// `z_i = g_i + h d_i ∂g/∂t + ∂g/∂y u_i^y`, that is `u^Q = h M z` with
/// `M = γ (I − γ C)⁻¹` (which is Γ). Whatever the step takes from the increments through
/// weights `v` — the new solution (`m`), the error estimate (`u_8`), the dense output's `k_r`
/// (`H_r`) — it takes from the `z_i` through `h Mᵀ v`: for the solution, Hairer–Wanner's `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadratureWeights {
    /// `Mᵀ m`: `Q_1 = Q_0 + h Σ_i b_i z_i`.
    pub solution: [f64; STAGES],
    /// `Mᵀ e_8`: the error estimate `u_8^Q = h Σ_i e_i z_i`.
    pub error: [f64; STAGES],
    /// `Mᵀ H_r`: the dense output's `k_r^Q = h Σ_i w_ri z_i`.
    pub dense: [[f64; STAGES]; 3],
}

/// [`QuadratureWeights`] of Rodas5P.
pub const QUADRATURE: QuadratureWeights = {
    let mut m = A[STAGES - 1];
    m[STAGES - 1] = 1.0;
    let mut e = [0.0; STAGES];
    e[STAGES - 1] = 1.0;
    QuadratureWeights {
        solution: transposed_gamma_times(m),
        error: transposed_gamma_times(e),
        dense: [
            transposed_gamma_times(H[0]),
            transposed_gamma_times(H[1]),
            transposed_gamma_times(H[2]),
        ],
    }
};

/// `Γᵀ v` with `Γ = γ (I − γ C)⁻¹`: back substitution in `(I − γ C)ᵀ x = v`, then `γ x`.
const fn transposed_gamma_times(v: [f64; STAGES]) -> [f64; STAGES] {
    let mut x = [0.0; STAGES];
    let mut i = STAGES;
    while i > 0 {
        i -= 1;
        let mut s = v[i];
        let mut k = i + 1;
        while k < STAGES {
            s += GAMMA * C[k][i] * x[k];
            k += 1;
        }
        x[i] = s;
    }
    let mut i = 0;
    while i < STAGES {
        x[i] *= GAMMA;
        i += 1;
    }
    x
}

/// Order of the method.
pub const ORDER: u32 = 5;

/// Order of the embedded method (the error estimate is `O(h^(EMBEDDED_ORDER + 1))`).
pub const EMBEDDED_ORDER: u32 = 4;

/// Order of the dense output (measured by the tests below).
pub const DENSE_ORDER: u32 = 4;

#[cfg(test)]
mod tests {
    //! The order conditions of Rosenbrock methods (Hairer–Wanner, *Solving ODEs II*, Sec.
    //! IV.7, Theorem 7.4 and Table 7.1), checked on every rooted tree up to order 6: with
    //! `β = α + Γ` (Γ with its diagonal), the elementary weight of a vertex with one child
    //! uses β and of a vertex with several children uses α, and the condition for tree t is
    //! `Σ b_j Φ_j(t) = 1/γ(t)`. Non-autonomous problems are the autonomous case of the
    //! system augmented with `t' = 1`, given `c = α 1` and `d = Γ 1`, which are checked too.
    use super::*;

    const S: usize = STAGES;
    type Mat = [[f64; S]; S];

    /// A rooted tree: its subtrees.
    #[derive(Clone, Debug)]
    struct Tree(Vec<Tree>);

    impl Tree {
        fn order(&self) -> usize {
            1 + self.0.iter().map(Tree::order).sum::<usize>()
        }
        /// The density γ(t) = |t| Π γ(subtrees).
        fn density(&self) -> f64 {
            self.order() as f64 * self.0.iter().map(Tree::density).product::<f64>()
        }
        /// A canonical name, equal for equal trees.
        fn canonical(&self) -> String {
            let mut kids: Vec<String> = self.0.iter().map(Tree::canonical).collect();
            kids.sort();
            format!("[{}]", kids.concat())
        }
        /// Every tree with one more vertex, attached anywhere.
        fn grown(&self) -> Vec<Tree> {
            let mut out = vec![{
                let mut t = self.clone();
                t.0.push(Tree(Vec::new()));
                t
            }];
            for (i, child) in self.0.iter().enumerate() {
                for g in child.grown() {
                    let mut t = self.clone();
                    t.0[i] = g;
                    out.push(t);
                }
            }
            out
        }
        /// Elementary weights Φ(t), one per stage.
        fn weights(&self, alpha: &Mat, beta: &Mat) -> [f64; S] {
            let times = |m: &Mat, v: [f64; S]| -> [f64; S] {
                std::array::from_fn(|i| (0..S).map(|j| m[i][j] * v[j]).sum())
            };
            match self.0.as_slice() {
                [] => [1.0; S],
                [only] => times(beta, only.weights(alpha, beta)),
                many => many.iter().fold([1.0; S], |acc, t| {
                    let w = times(alpha, t.weights(alpha, beta));
                    std::array::from_fn(|i| acc[i] * w[i])
                }),
            }
        }
    }

    /// Every rooted tree of each order 1..=max, deduplicated.
    fn trees_up_to(max: usize) -> Vec<Vec<Tree>> {
        let mut by_order = vec![vec![Tree(Vec::new())]];
        while by_order.len() < max {
            let mut seen = std::collections::BTreeMap::new();
            for t in by_order.last().unwrap() {
                for g in t.grown() {
                    seen.entry(g.canonical()).or_insert(g);
                }
            }
            by_order.push(seen.into_values().collect());
        }
        by_order
    }

    fn matmul(a: &Mat, b: &Mat) -> Mat {
        std::array::from_fn(|i| std::array::from_fn(|j| (0..S).map(|k| a[i][k] * b[k][j]).sum()))
    }

    fn row_times(v: &[f64; S], m: &Mat) -> [f64; S] {
        std::array::from_fn(|j| (0..S).map(|i| v[i] * m[i][j]).sum())
    }

    /// Γ from Γ⁻¹ = diag(1/γ) − C, by forward substitution (Γ is lower triangular).
    fn gamma_matrix() -> Mat {
        let inv: Mat = std::array::from_fn(|i| {
            std::array::from_fn(|j| if i == j { 1.0 / GAMMA } else { -C[i][j] })
        });
        let mut g = [[0.0; S]; S];
        for col in 0..S {
            for i in 0..S {
                let rhs = if i == col { 1.0 } else { 0.0 };
                let s: f64 = (0..i).map(|k| inv[i][k] * g[k][col]).sum();
                let row = &mut g[i];
                row[col] = (rhs - s) / inv[i][i];
            }
        }
        g
    }

    /// Hairer–Wanner's (α, β, Γ) from the transformed coefficients.
    fn classical_form() -> (Mat, Mat, Mat) {
        let gamma = gamma_matrix();
        let alpha = matmul(&A, &gamma);
        let beta = std::array::from_fn(|i| std::array::from_fn(|j| alpha[i][j] + gamma[i][j]));
        (alpha, beta, gamma)
    }

    /// Weights `m` of the solution and `m̂` of the embedded solution on the increments `u`.
    fn increment_weights() -> ([f64; S], [f64; S]) {
        let mut m = A[S - 1];
        m[S - 1] = 1.0;
        (m, A[S - 1])
    }

    /// Weights on `u` of the dense output at θ.
    fn dense_increment_weights(theta: f64) -> [f64; S] {
        let (m, _) = increment_weights();
        std::array::from_fn(|i| {
            theta * m[i]
                + theta * (1.0 - theta) * (H[0][i] + theta * H[1][i] + theta * theta * H[2][i])
        })
    }

    /// The largest defect |b·Φ(t) − θ^|t|/γ(t)| over the trees of each order.
    fn defects(b: &[f64; S], theta: f64, max_order: usize) -> Vec<f64> {
        let (alpha, beta, _) = classical_form();
        trees_up_to(max_order)
            .iter()
            .map(|trees| {
                trees
                    .iter()
                    .map(|t| {
                        let phi = t.weights(&alpha, &beta);
                        let lhs: f64 = (0..S).map(|j| b[j] * phi[j]).sum();
                        (lhs - theta.powi(t.order() as i32) / t.density()).abs()
                    })
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    #[test]
    fn tree_counts_are_the_known_ones() {
        let counts: Vec<usize> = trees_up_to(6).iter().map(Vec::len).collect();
        assert_eq!(counts, [1, 1, 2, 4, 9, 20]);
    }

    /// c = α 1 and d = Γ 1: what makes the ∂f/∂t terms the augmented system's Jacobian.
    #[test]
    fn nodes_and_time_coefficients_are_row_sums() {
        let (alpha, _, gamma) = classical_form();
        for i in 0..S {
            let c: f64 = alpha[i].iter().sum();
            let d: f64 = gamma[i].iter().sum();
            assert!(
                (c - NODES[i]).abs() < 1e-13,
                "c[{i}] = {} vs α row sum {c}",
                NODES[i]
            );
            assert!(
                (d - D[i]).abs() < 1e-13,
                "d[{i}] = {} vs Γ row sum {d}",
                D[i]
            );
            assert!((gamma[i][i] - GAMMA).abs() < 1e-15);
        }
    }

    /// Order 5: every condition up to order 5 holds, and not every one of order 6.
    #[test]
    fn method_has_order_five() {
        let (m, _) = increment_weights();
        let b = row_times(&m, &gamma_matrix());
        let d = defects(&b, 1.0, 6);
        for (q, defect) in d.iter().enumerate().take(ORDER as usize) {
            assert!(*defect < 1e-12, "order {}: defect {defect:e}", q + 1);
        }
        assert!(d[5] > 1e-4, "order 6 holds too? {:e}", d[5]);
    }

    /// The quadratures' weights are Γᵀ times the increments' weights: Hairer–Wanner's b for
    /// the solution, and the same transformation for the error estimate and the dense rows.
    #[test]
    fn quadrature_weights_are_gamma_transposed_times_the_increment_weights() {
        let gamma = gamma_matrix();
        let (m, _) = increment_weights();
        let mut e = [0.0; S];
        e[S - 1] = 1.0;
        let cases = [
            (QUADRATURE.solution, row_times(&m, &gamma)),
            (QUADRATURE.error, row_times(&e, &gamma)),
            (QUADRATURE.dense[0], row_times(&H[0], &gamma)),
            (QUADRATURE.dense[1], row_times(&H[1], &gamma)),
            (QUADRATURE.dense[2], row_times(&H[2], &gamma)),
        ];
        for (got, want) in cases {
            for i in 0..S {
                assert!(
                    (got[i] - want[i]).abs() <= 1e-12 * want[i].abs().max(1.0),
                    "{got:?} vs {want:?}"
                );
            }
        }
        // For Q' = g(t) the step is Q + h Σ b_i g(t + c_i h) + h² (Σ b_i d_i) g'(t): a rule
        // of order 5 when Σ b = 1, Σ b (c + d) = 1/2 and Σ b c^k = 1/(k + 1) for k = 2..4.
        let b = QUADRATURE.solution;
        for k in 0..5 {
            let s: f64 = (0..S)
                .map(|i| b[i] * (NODES[i].powi(k) + if k == 1 { D[i] } else { 0.0 }))
                .sum();
            assert!((s - 1.0 / f64::from(k + 1)).abs() < 1e-12, "k = {k}: {s}");
        }
    }

    /// Order 4 for the embedded solution (the last stage point), not 5.
    #[test]
    fn embedded_method_has_order_four() {
        let (_, m_hat) = increment_weights();
        let b_hat = row_times(&m_hat, &gamma_matrix());
        let d = defects(&b_hat, 1.0, 5);
        for (q, defect) in d.iter().enumerate().take(EMBEDDED_ORDER as usize) {
            assert!(*defect < 1e-12, "order {}: defect {defect:e}", q + 1);
        }
        assert!(d[4] > 1e-4, "the embedded method has order 5? {:e}", d[4]);
    }

    /// The dense output has order 4 at every θ in (0, 1] (the conditions are polynomials of
    /// degree ≤ 5 in θ, so eleven points cover them), order 5 only at θ = 1.
    #[test]
    fn dense_output_has_order_four() {
        let gamma = gamma_matrix();
        let mut worst_order5: f64 = 0.0;
        for k in 1..=11 {
            let theta = k as f64 / 11.0;
            let b = row_times(&dense_increment_weights(theta), &gamma);
            let d = defects(&b, theta, 5);
            for (q, defect) in d.iter().enumerate().take(DENSE_ORDER as usize) {
                assert!(*defect < 1e-11, "θ = {theta}, order {}: {defect:e}", q + 1);
            }
            if k < 11 {
                worst_order5 = worst_order5.max(d[4]);
            } else {
                assert!(d[4] < 1e-12, "at θ = 1 the dense output is the solution");
            }
        }
        assert!(
            worst_order5 > 1e-5,
            "order 5 inside the step? {worst_order5:e}"
        );
    }

    /// Stability function R(z) = 1 + z bᵀ (I − zβ)⁻¹ 1 (complex z as (re, im)).
    fn stability(b: &[f64; S], z: (f64, f64)) -> (f64, f64) {
        let (_, beta, _) = classical_form();
        let mul = |a: (f64, f64), c: (f64, f64)| (a.0 * c.0 - a.1 * c.1, a.0 * c.1 + a.1 * c.0);
        let div = |a: (f64, f64), c: (f64, f64)| {
            let d = c.0 * c.0 + c.1 * c.1;
            ((a.0 * c.0 + a.1 * c.1) / d, (a.1 * c.0 - a.0 * c.1) / d)
        };
        // v = (I − zβ)⁻¹ 1, lower triangular.
        let mut v = [(0.0, 0.0); S];
        for i in 0..S {
            let mut rhs = (1.0, 0.0);
            for j in 0..i {
                let t = mul(mul(z, (beta[i][j], 0.0)), v[j]);
                rhs = (rhs.0 + t.0, rhs.1 + t.1);
            }
            let diag = (1.0 - z.0 * beta[i][i], -z.1 * beta[i][i]);
            v[i] = div(rhs, diag);
        }
        let btv = v
            .iter()
            .zip(b)
            .fold((0.0, 0.0), |s, (vi, bi)| (s.0 + bi * vi.0, s.1 + bi * vi.1));
        let zbtv = mul(z, btv);
        (1.0 + zbtv.0, zbtv.1)
    }

    /// L-stable: |R(iω)| ≤ 1 along the imaginary axis, |R| ≤ 1 in the left half-plane
    /// sampled, and R(−∞) = 0; the same for the embedded method.
    #[test]
    fn method_and_embedded_method_are_l_stable() {
        let gamma = gamma_matrix();
        let (m, m_hat) = increment_weights();
        for (name, w) in [("method", m), ("embedded", m_hat)] {
            let b = row_times(&w, &gamma);
            for k in -40..=80 {
                let omega = 10f64.powf(k as f64 / 10.0);
                let r = stability(&b, (0.0, omega));
                let abs = r.0.hypot(r.1);
                assert!(abs <= 1.0 + 1e-12, "{name}: |R(i{omega:e})| = {abs}");
                for angle in [0.1, 0.5, 1.0, 1.5] {
                    let z = (-omega * f64::cos(angle), omega * f64::sin(angle));
                    let r = stability(&b, z);
                    assert!(r.0.hypot(r.1) <= 1.0 + 1e-12, "{name}: |R({z:?})| > 1");
                }
            }
            let far = stability(&b, (-1e12, 0.0));
            assert!(far.0.abs() < 1e-9, "{name}: R(-1e12) = {far:?}");
        }
    }
}
