//! Where a native integrator keeps its vectors and matrices.
//!
//! [`Fixed<N>`] keeps them in arrays whose length is a const generic: no heap allocation, and
//! loops whose trip count the compiler knows, so a 2- or 9-state step is a few hundred
//! straight-line floating-point operations. [`Heap`] keeps them in `Vec`s sized at run time,
//! for systems of any size. The integrators ([`crate::rk45::Rk45`], [`crate::rodas::Rodas`])
//! have one generic core over [`Storage`]; the arithmetic, and so every result, is the same on
//! both.

use std::fmt::Debug;

/// A buffer of `f64`: a state-sized vector, or an n × n matrix stored column-major.
pub trait Buffer: Clone + Debug {
    /// A zeroed buffer of `len` values (ignored where the length is fixed).
    fn zeroed(len: usize) -> Self;
    /// The values.
    fn as_slice(&self) -> &[f64];
    /// The values, mutably.
    fn as_mut_slice(&mut self) -> &mut [f64];
}

impl<const N: usize> Buffer for [f64; N] {
    #[inline(always)]
    fn zeroed(_len: usize) -> Self {
        [0.0; N]
    }
    #[inline(always)]
    fn as_slice(&self) -> &[f64] {
        self
    }
    #[inline(always)]
    fn as_mut_slice(&mut self) -> &mut [f64] {
        self
    }
}

/// An N × N matrix, column by column.
impl<const N: usize> Buffer for [[f64; N]; N] {
    #[inline(always)]
    fn zeroed(_len: usize) -> Self {
        [[0.0; N]; N]
    }
    #[inline(always)]
    fn as_slice(&self) -> &[f64] {
        self.as_flattened()
    }
    #[inline(always)]
    fn as_mut_slice(&mut self) -> &mut [f64] {
        self.as_flattened_mut()
    }
}

impl Buffer for Vec<f64> {
    fn zeroed(len: usize) -> Self {
        vec![0.0; len]
    }
    #[inline(always)]
    fn as_slice(&self) -> &[f64] {
        self
    }
    #[inline(always)]
    fn as_mut_slice(&mut self) -> &mut [f64] {
        self
    }
}

/// A buffer of row indices (the pivots of an LU factorisation).
pub trait IndexBuffer: Clone + Debug {
    /// A zeroed buffer of `len` indices (ignored where the length is fixed).
    fn zeroed(len: usize) -> Self;
    /// The indices.
    fn as_slice(&self) -> &[usize];
    /// The indices, mutably.
    fn as_mut_slice(&mut self) -> &mut [usize];
}

impl<const N: usize> IndexBuffer for [usize; N] {
    #[inline(always)]
    fn zeroed(_len: usize) -> Self {
        [0; N]
    }
    #[inline(always)]
    fn as_slice(&self) -> &[usize] {
        self
    }
    #[inline(always)]
    fn as_mut_slice(&mut self) -> &mut [usize] {
        self
    }
}

impl IndexBuffer for Vec<usize> {
    fn zeroed(len: usize) -> Self {
        vec![0; len]
    }
    #[inline(always)]
    fn as_slice(&self) -> &[usize] {
        self
    }
    #[inline(always)]
    fn as_mut_slice(&mut self) -> &mut [usize] {
        self
    }
}

/// A storage scheme: the buffer types an integrator uses for a system's states.
pub trait Storage: 'static {
    /// A state-sized vector.
    type Vector: Buffer;
    /// An n × n matrix, column-major.
    type Matrix: Buffer;
    /// n row indices.
    type Pivots: IndexBuffer;
    /// The one dimension this storage holds, or `None` for any.
    const FIXED: Option<usize>;
    /// Short name for reports ("fixed", "heap").
    const NAME: &'static str;

    /// The dimension of a system of `n` states in this storage: the constant `N` for
    /// [`Fixed<N>`] (so loop bounds are known at compile time), `n` itself for [`Heap`].
    #[inline(always)]
    fn dim(n: usize) -> usize {
        match Self::FIXED {
            Some(fixed) => fixed,
            None => n,
        }
    }
}

/// Arrays of a compile-time length `N`, on the stack (inside the integrator).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fixed<const N: usize>;

impl<const N: usize> Storage for Fixed<N> {
    type Vector = [f64; N];
    type Matrix = [[f64; N]; N];
    type Pivots = [usize; N];
    const FIXED: Option<usize> = Some(N);
    const NAME: &'static str = "fixed";
}

/// `Vec`s sized at run time: any dimension.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Heap;

impl Storage for Heap {
    type Vector = Vec<f64>;
    type Matrix = Vec<f64>;
    type Pivots = Vec<usize>;
    const FIXED: Option<usize> = None;
    const NAME: &'static str = "heap";
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fixed_matrix_is_column_major_and_flat() {
        let mut m = <[[f64; 3]; 3] as Buffer>::zeroed(3);
        m[1][2] = 7.0; // column 1, row 2
        assert_eq!(Buffer::as_slice(&m).len(), 9);
        assert_eq!(Buffer::as_slice(&m)[3 + 2], 7.0);
        assert_eq!(Fixed::<3>::dim(5), 3);
        assert_eq!(Heap::dim(5), 5);
        assert_eq!(<Vec<f64> as Buffer>::zeroed(4).len(), 4);
    }
}
