//! A band matrix view, for Jacobians whose nonzeros lie near the diagonal.

use std::ops::{Index, IndexMut};

/// An `n`-by-`n` band matrix with `upper` super-diagonals and `lower` sub-diagonals, viewed
/// over LINPACK-style band storage (the layout of SUNDIALS' `SUNBandMatrix`): column `j` is
/// `ldim` consecutive values, entry `(i, j)` at offset `j·ldim + (i − j + stored_upper)`.
///
/// Entries inside the band are read and written with `m[(i, j)]`; indexing outside the band
/// panics (a bug in the caller: the band solver would silently ignore the value).
///
/// ```
/// use evsim::ode::BandMatrixMut;
/// // A tridiagonal 3-by-3 matrix.
/// let mut storage = vec![0.0; 3 * 3];
/// let mut m = BandMatrixMut::new(&mut storage, 3, 1, 1).unwrap();
/// m[(0, 0)] = 2.0;
/// m[(1, 0)] = -1.0;
/// assert_eq!(m[(1, 0)], -1.0);
/// assert!(!m.in_band(2, 0));
/// ```
#[derive(Debug)]
pub struct BandMatrixMut<'a> {
    data: &'a mut [f64],
    n: usize,
    upper: usize,
    lower: usize,
    stored_upper: usize,
    ldim: usize,
}

impl<'a> BandMatrixMut<'a> {
    /// A view with the minimal storage: `ldim = upper + lower + 1`. `None` if `data` is too
    /// short for `n` columns.
    pub fn new(data: &'a mut [f64], n: usize, upper: usize, lower: usize) -> Option<Self> {
        Self::with_storage(data, n, upper, lower, upper)
    }

    /// A view over storage with `stored_upper ≥ upper` rows above the diagonal (the extra
    /// room an LU factorisation fills in): `ldim = stored_upper + lower + 1`. `None` if the
    /// shape is inconsistent or `data` is too short.
    pub fn with_storage(
        data: &'a mut [f64],
        n: usize,
        upper: usize,
        lower: usize,
        stored_upper: usize,
    ) -> Option<Self> {
        let ldim = stored_upper.checked_add(lower)?.checked_add(1)?;
        if stored_upper < upper || data.len() < n.checked_mul(ldim)? {
            return None;
        }
        Some(BandMatrixMut {
            data,
            n,
            upper,
            lower,
            stored_upper,
            ldim,
        })
    }

    /// Number of rows (and columns).
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Number of super-diagonals.
    pub fn upper(&self) -> usize {
        self.upper
    }

    /// Number of sub-diagonals.
    pub fn lower(&self) -> usize {
        self.lower
    }

    /// Whether `(i, j)` lies inside the matrix and its band.
    pub fn in_band(&self, i: usize, j: usize) -> bool {
        i < self.n && j < self.n && i + self.upper >= j && i <= j + self.lower
    }

    /// Set every stored value to zero.
    pub fn fill_zero(&mut self) {
        self.data[..self.n * self.ldim].fill(0.0);
    }

    fn offset(&self, i: usize, j: usize) -> usize {
        assert!(
            self.in_band(i, j),
            "({i}, {j}) lies outside the {n}x{n} band matrix with {u} super- and {l} sub-diagonals",
            n = self.n,
            u = self.upper,
            l = self.lower
        );
        j * self.ldim + self.stored_upper + i - j
    }
}

impl Index<(usize, usize)> for BandMatrixMut<'_> {
    type Output = f64;
    fn index(&self, (i, j): (usize, usize)) -> &f64 {
        &self.data[self.offset(i, j)]
    }
}

impl IndexMut<(usize, usize)> for BandMatrixMut<'_> {
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut f64 {
        let k = self.offset(i, j);
        &mut self.data[k]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn entries_land_where_linpack_band_storage_puts_them() {
        // n = 4, one super- and two sub-diagonals, one extra stored row above (smu = 2).
        let mut storage = vec![0.0; 4 * 5];
        let mut m = BandMatrixMut::with_storage(&mut storage, 4, 1, 2, 2).unwrap();
        for j in 0..4 {
            for i in 0..4 {
                if m.in_band(i, j) {
                    m[(i, j)] = (10 * i + j) as f64;
                }
            }
        }
        // Column j starts at j·ldim; row i sits at stored_upper + i − j within it.
        assert_eq!(storage[2], 0.0); // (0,0) at offset 0·5 + 2
        assert_eq!(storage[3], 10.0); // (1,0)
        assert_eq!(storage[4], 20.0); // (2,0)
        assert_eq!(storage[5 + 1], 1.0); // (0,1)
        assert_eq!(storage[3 * 5 + 2], 33.0); // (3,3)
        assert_eq!(storage[3 * 5 + 1], 23.0); // (2,3)
        assert_eq!(storage[3 * 5], 0.0, "the LU fill-in row is left alone");
    }

    #[test]
    fn the_band_is_exactly_upper_and_lower() {
        let mut storage = vec![0.0; 5 * 3];
        let m = BandMatrixMut::new(&mut storage, 5, 1, 1).unwrap();
        assert!(m.in_band(0, 1) && m.in_band(1, 0) && m.in_band(4, 4));
        assert!(!m.in_band(0, 2) && !m.in_band(2, 0) && !m.in_band(5, 5));
    }

    #[test]
    #[should_panic(expected = "outside the 5x5 band matrix")]
    fn writing_outside_the_band_panics() {
        let mut storage = vec![0.0; 5 * 3];
        let mut m = BandMatrixMut::new(&mut storage, 5, 1, 1).unwrap();
        m[(3, 0)] = 1.0;
    }

    #[test]
    fn inconsistent_shapes_are_refused() {
        let mut short = vec![0.0; 5];
        assert!(BandMatrixMut::new(&mut short, 5, 1, 1).is_none());
        let mut storage = vec![0.0; 20];
        assert!(BandMatrixMut::with_storage(&mut storage, 4, 2, 1, 1).is_none());
    }
}
