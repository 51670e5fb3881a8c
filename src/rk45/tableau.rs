//! The Dormand–Prince 5(4) tableau and its dense-output coefficients.
//!
//! Sources: J. R. Dormand and P. J. Prince, "A family of embedded Runge–Kutta formulae",
//! J. Comput. Appl. Math. 6 (1980) 19–26; E. Hairer, S. P. Nørsett and G. Wanner, *Solving
//! Ordinary Differential Equations I*, 2nd ed., Springer 1993, Table II.5.2 (the tableau) and
//! Hairer's Fortran code `dopri5.f` (the error coefficients `E1..E7` and the dense-output
//! coefficients `D1..D7` of its 4th-order continuous extension).

/// Nodes `c_i`.
pub const C: [f64; 7] = [0.0, 1.0 / 5.0, 3.0 / 10.0, 4.0 / 5.0, 8.0 / 9.0, 1.0, 1.0];

/// Coupling coefficients `a_ij`, row `i` (stage `i + 1`) uses the first `i` entries.
pub const A: [[f64; 6]; 7] = [
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    // The 5th-order weights: stage 7 is evaluated at the new solution (FSAL).
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];

/// Error-estimate coefficients `b_i - b̂_i` (`E1..E7` in `dopri5.f`).
pub const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// Dense-output coefficients (`D1..D7` in `dopri5.f`; `D2` is zero).
pub const D: [f64; 7] = [
    -12715105075.0 / 11282082432.0,
    0.0,
    87487479700.0 / 32700410799.0,
    -10690763975.0 / 1880347072.0,
    701980252875.0 / 199316789632.0,
    -1453857185.0 / 822651844.0,
    69997945.0 / 29380423.0,
];

#[cfg(test)]
mod tests {
    use super::*;

    /// Row sums of A equal the nodes, and the weights of both embedded methods sum to one.
    #[test]
    fn tableau_is_consistent() {
        for (row, c) in A.iter().zip(C) {
            let sum: f64 = row.iter().sum();
            assert!((sum - c).abs() < 1e-15, "row sum {sum} vs c {c}");
        }
        let b: f64 = A[6].iter().sum();
        assert!((b - 1.0).abs() < 1e-15);
        let e: f64 = E.iter().sum();
        assert!(e.abs() < 1e-15, "b - b̂ must sum to zero, got {e}");
    }

    /// The 5th-order weights satisfy the order conditions Σb c^k = 1/(k+1), k < 5.
    #[test]
    fn fifth_order_quadrature_conditions() {
        for k in 0..5 {
            let sum: f64 = (0..6).map(|i| A[6][i] * C[i].powi(k)).sum();
            assert!(
                (sum - 1.0 / (k as f64 + 1.0)).abs() < 1e-14,
                "k = {k}: {sum}"
            );
        }
    }
}
