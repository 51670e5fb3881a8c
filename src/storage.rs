//! Where a native integrator keeps its vectors and matrices.
//!
//! A native integrator's vectors hold the states followed by the quadratures
//! ([`crate::ode::OdeSystem::num_quadratures`]), one contiguous vector as the
//! [`crate::ode::Integrator`] interface presents it; its matrices are n × n (n states), and its
//! Jacobian is the n state columns of the whole system's, `∂f/∂y` over `∂g/∂y` (nothing
//! depends on a quadrature, so its columns are zero and not stored).
//!
//! [`Fixed<S, W>`] keeps them in arrays whose sizes are const generics: S states exactly, and
//! vectors of width W ≥ S + nq, the lanes past the quadratures padding that stays zero. No
//! heap allocation, and loops whose trip counts the compiler knows, so a 2-state step is a
//! few hundred straight-line floating-point operations, two lanes at a time. [`Fixed<N>`] is
//! `Fixed<N, N>`: N states, no quadratures. [`Heap`] keeps everything in `Vec`s sized at run
//! time, for systems of any size. The integrators ([`crate::rk45::Rk45`],
//! [`crate::rodas::Rodas`]) have one generic core over [`Storage`]; the arithmetic on the
//! states and quadratures, and so every result, is the same on every storage.

use std::fmt::Debug;

/// A buffer of `f64`: a vector, or a matrix stored column-major.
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

/// An R × C matrix, column by column.
impl<const R: usize, const C: usize> Buffer for [[f64; R]; C] {
    #[inline(always)]
    fn zeroed(_len: usize) -> Self {
        [[0.0; R]; C]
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

/// A storage scheme: the buffer types an integrator uses for a system of n states and nq
/// quadratures.
pub trait Storage: 'static {
    /// States then quadratures, [`Storage::width`] values.
    type Vector: Buffer;
    /// The Jacobian's n state columns, each [`Storage::width`] long (∂f/∂y above ∂g/∂y),
    /// column-major.
    type Jacobian: Buffer;
    /// An n × n matrix, column-major.
    type Matrix: Buffer;
    /// n row indices.
    type Pivots: IndexBuffer;
    /// The states and the vector width this storage holds, or `None` for any.
    const FIXED: Option<(usize, usize)>;
    /// Short name for reports ("fixed", "heap").
    const NAME: &'static str;

    /// Whether a system of `n` states and `nq` quadratures fits.
    fn fits(n: usize, nq: usize) -> bool {
        match Self::FIXED {
            Some((s, w)) => n == s && n + nq <= w,
            None => true,
        }
    }

    /// The number of states, `n`: the constant `S` for [`Fixed<S, W>`] (so loop bounds are
    /// known at compile time), `n` itself for [`Heap`].
    #[inline(always)]
    fn states(n: usize) -> usize {
        match Self::FIXED {
            Some((s, _)) => s,
            None => n,
        }
    }

    /// The length of a vector: the constant `W` for [`Fixed<S, W>`], `n + nq` for [`Heap`].
    #[inline(always)]
    fn width(n: usize, nq: usize) -> usize {
        match Self::FIXED {
            Some((_, w)) => w,
            None => n + nq,
        }
    }
}

/// Arrays of compile-time sizes, inside the integrator: `S` states, vectors `W` wide.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Fixed<const S: usize, const W: usize = S>;

impl<const S: usize, const W: usize> Storage for Fixed<S, W> {
    type Vector = [f64; W];
    type Jacobian = [[f64; W]; S];
    type Matrix = [[f64; S]; S];
    type Pivots = [usize; S];
    const FIXED: Option<(usize, usize)> = Some((S, W));
    const NAME: &'static str = "fixed";
}

/// `Vec`s sized at run time: any dimension.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Heap;

impl Storage for Heap {
    type Vector = Vec<f64>;
    type Jacobian = Vec<f64>;
    type Matrix = Vec<f64>;
    type Pivots = Vec<usize>;
    const FIXED: Option<(usize, usize)> = None;
    const NAME: &'static str = "heap";
}

/// The fixed-size storages the simulation layer instantiates, as `(states, width)`: every
/// system of 1 to 12 states without quadratures, and 1 to 4 states with up to 12
/// quadratures in widths padded to a multiple of 4 quadrature lanes (the EV model, 2 states
/// and 7 quadratures, runs on `Fixed<2, 10>`). Anything else runs on [`Heap`].
pub fn fixed_size_for(n: usize, nq: usize) -> Option<(usize, usize)> {
    match (n, nq) {
        (1..=12, 0) => Some((n, n)),
        (1..=4, 1..=12) => Some((n, n + nq.div_ceil(4) * 4)),
        _ => None,
    }
}

/// `f(t, y)` into `out[..n]` and the quadratures' `g(t, y)` into `out[n..n + nq]`, from the
/// states `y[..n]`: one right-hand-side evaluation (the fused one where there are
/// quadratures).
#[inline(always)]
pub(crate) fn eval_rhs<P: crate::ode::OdeSystem + ?Sized>(
    problem: &mut P,
    t: f64,
    y: &[f64],
    out: &mut [f64],
    n: usize,
    nq: usize,
) -> crate::ode::CallbackResult {
    if nq == 0 {
        problem.rhs(t, &y[..n], &mut out[..n])
    } else {
        let (f, g) = out.split_at_mut(n);
        problem.rhs_with_quadratures(t, &y[..n], f, &mut g[..nq])
    }
}

/// The first of the first `len` values of `v` that is not finite, with its index. The usual
/// answer, none, takes one branch-free pass over the whole slice (whose padding is zero):
/// an infinity or a NaN has every exponent bit set, so adding one unit of the exponent's
/// lowest bit carries into the sign bit exactly for them, and or-ing those sums vectorizes
/// with SSE2's integer and/add/or (a 64-bit compare would need SSE4.1, and adding floats
/// cannot be reordered).
#[inline(always)]
pub(crate) fn non_finite(v: &[f64], len: usize) -> Option<(usize, f64)> {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    const EXPONENT_LSB: u64 = 0x0010_0000_0000_0000;
    let carried = v.iter().fold(0u64, |acc, x| {
        acc | ((x.to_bits() & EXPONENT) + EXPONENT_LSB)
    });
    if carried >> 63 == 0 {
        return None;
    }
    v[..len]
        .iter()
        .position(|x| !x.is_finite())
        .map(|i| (i, v[i]))
}

/// Absolute tolerances of the error test, lane by lane over a vector of `width`: the states'
/// `atol`, then the quadratures' under `control`, infinite where a quadrature is out of the
/// error test (its weighted error is then exactly 0) and on the padding. Also the number of
/// components in the error test.
pub(crate) fn error_weights<V: Buffer>(
    atol: &crate::ode::AbsTol,
    control: &crate::ode::QuadratureControl,
    n: usize,
    nq: usize,
    width: usize,
) -> (V, usize) {
    let mut w = V::zeroed(width);
    let mut counted = n;
    for (i, a) in w.as_mut_slice().iter_mut().enumerate() {
        *a = if i < n {
            atol.get(i)
        } else if i < n + nq && control.controls(i - n) {
            counted += 1;
            match control {
                crate::ode::QuadratureControl::On(q) => q.get(i - n),
                crate::ode::QuadratureControl::Off => f64::INFINITY,
            }
        } else {
            f64::INFINITY
        };
    }
    (w, counted)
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
        let j = <[[f64; 10]; 2] as Buffer>::zeroed(0);
        assert_eq!(Buffer::as_slice(&j).len(), 20);
        assert_eq!(Fixed::<3>::states(5), 3);
        assert_eq!(Fixed::<2, 10>::width(2, 7), 10);
        assert_eq!(Heap::states(5), 5);
        assert_eq!(Heap::width(2, 7), 9);
        assert_eq!(<Vec<f64> as Buffer>::zeroed(4).len(), 4);
    }

    #[test]
    fn non_finite_values_are_found_and_finite_ones_pass() {
        let mut v = [
            1.0,
            -2.5e300,
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            -f64::MAX,
        ];
        // The largest finite exponent must not carry into the sign bit.
        assert_eq!(non_finite(&v, 8), None);
        for bad in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            v[4] = bad;
            let (i, x) = non_finite(&v, 6).unwrap();
            assert_eq!(i, 4);
            assert!(!x.is_finite());
        }
    }

    #[test]
    fn what_fits_where() {
        assert!(Fixed::<2, 10>::fits(2, 7));
        assert!(Fixed::<2, 10>::fits(2, 8));
        assert!(!Fixed::<2, 10>::fits(2, 9));
        assert!(!Fixed::<2, 10>::fits(3, 7));
        assert!(Fixed::<4>::fits(4, 0) && !Fixed::<4>::fits(4, 1));
        assert!(Heap::fits(100, 100));
        assert_eq!(fixed_size_for(2, 7), Some((2, 10)));
        assert_eq!(fixed_size_for(4, 11), Some((4, 16)));
        assert_eq!(fixed_size_for(9, 0), Some((9, 9)));
        assert_eq!(fixed_size_for(5, 1), None);
        assert_eq!(fixed_size_for(13, 0), None);
        for (n, nq) in [(1, 1), (2, 7), (3, 12), (12, 0)] {
            let (s, w) = fixed_size_for(n, nq).unwrap();
            assert!(s == n && w >= n + nq);
        }
    }
}
