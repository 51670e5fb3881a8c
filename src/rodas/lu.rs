//! Dense LU factorisation with partial pivoting, in place on a column-major n × n slice, and
//! the solve with its factors: small enough for the compiler to unroll at a fixed n.

/// A zero (or non-finite) pivot in this column: the matrix is singular to working precision.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Singular(pub usize);

/// Factor `a` (column-major n × n) as `P a = L U` in place: `L` below the diagonal (unit
/// diagonal implied), `U` on and above it, but with `1 / u_kk` stored on the diagonal so the
/// solves multiply instead of divide. `pivots[k]` is the row swapped with row k.
#[inline(always)]
pub fn factor(a: &mut [f64], n: usize, pivots: &mut [usize]) -> Result<(), Singular> {
    debug_assert_eq!(a.len(), n * n);
    for k in 0..n {
        let mut p = k;
        let mut largest = a[k * n + k].abs();
        for i in k + 1..n {
            let v = a[k * n + i].abs();
            if v > largest {
                largest = v;
                p = i;
            }
        }
        pivots[k] = p;
        // `!(x > 0)` also catches NaN.
        if !(largest > 0.0 && largest.is_finite()) {
            return Err(Singular(k));
        }
        if p != k {
            for j in 0..n {
                a.swap(j * n + k, j * n + p);
            }
        }
        let inv = 1.0 / a[k * n + k];
        a[k * n + k] = inv;
        for i in k + 1..n {
            a[k * n + i] *= inv;
        }
        for j in k + 1..n {
            let t = a[j * n + k];
            // Jacobians of small physical models are sparse (quadratures have empty columns).
            if t != 0.0 {
                for i in k + 1..n {
                    a[j * n + i] -= t * a[k * n + i];
                }
            }
        }
    }
    Ok(())
}

/// Solve `A x = b` in place (`b` becomes `x`) with the factors of [`factor`].
#[inline(always)]
pub fn solve(lu: &[f64], n: usize, pivots: &[usize], b: &mut [f64]) {
    debug_assert_eq!(lu.len(), n * n);
    // The factorisation swapped whole rows (L included), so the permutation goes first.
    for (k, &p) in pivots.iter().enumerate().take(n) {
        b.swap(k, p);
    }
    for k in 0..n {
        let bk = b[k];
        if bk != 0.0 {
            for i in k + 1..n {
                b[i] -= lu[k * n + i] * bk;
            }
        }
    }
    for k in (0..n).rev() {
        let xk = b[k] * lu[k * n + k];
        b[k] = xk;
        if xk != 0.0 {
            for i in 0..k {
                b[i] -= lu[k * n + i] * xk;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A x = b against nalgebra's LU on matrices that need pivoting.
    #[test]
    fn solves_match_nalgebra() {
        for n in [1, 2, 3, 5, 9] {
            // A fixed, non-symmetric matrix with a small leading entry (forces a swap).
            let m = nalgebra::DMatrix::from_fn(n, n, |i, j| {
                let (i, j) = (i as f64, j as f64);
                if i == 0.0 && j == 0.0 {
                    1e-12
                } else {
                    ((1.3 * i + 0.7 * j).sin() + if i == j { 0.5 } else { 0.0 }) * (1.0 + i)
                }
            });
            let rhs = nalgebra::DVector::from_fn(n, |i, _| (i as f64 + 1.0).cos());
            let want = m.clone().lu().solve(&rhs).expect("nonsingular");
            let mut a = m.as_slice().to_vec();
            let mut piv = vec![0; n];
            factor(&mut a, n, &mut piv).unwrap();
            let mut x = rhs.as_slice().to_vec();
            solve(&a, n, &piv, &mut x);
            for i in 0..n {
                assert!(
                    (x[i] - want[i]).abs() <= 1e-10 * want[i].abs().max(1.0),
                    "n = {n}: x[{i}] = {} vs {}",
                    x[i],
                    want[i]
                );
            }
        }
    }

    #[test]
    fn singular_matrix_is_reported() {
        let mut a = vec![1.0, 2.0, 2.0, 4.0];
        let mut piv = vec![0; 2];
        assert_eq!(factor(&mut a, 2, &mut piv), Err(Singular(1)));
        let mut nan = vec![f64::NAN, 0.0, 0.0, 1.0];
        assert_eq!(factor(&mut nan, 2, &mut piv), Err(Singular(0)));
    }
}
