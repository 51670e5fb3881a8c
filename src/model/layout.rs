//! The state vector's layout, which depends on the elements a scenario switches on, and
//! [`StateVec`], the inline vector a sample keeps it in.
//!
//! The dynamic states come first — `q1 − q10`, `p11`, then the voltage of each RC pair of a
//! Thevenin battery — and the quadratures follow: distance, the charge and energy books of
//! the base model, then the books of the elements that are on, in a fixed order. With no
//! element on the layout is the base model's nine entries, and the index constants of
//! [`super`] ([`super::DISTANCE`], …, [`super::E_BRAKE`]) hold.

use serde::{Serialize, Serializer};

/// The most entries a state vector can have: two dynamic states, two RC voltages, seven base
/// quadratures and five element books.
pub const MAX_ENTRIES: usize = 16;

/// A state vector (states, then quadratures) stored inline: `Copy`, no heap allocation,
/// dereferences to `[f64]`. A trajectory keeps one per sample, and a drive is sampled
/// hundreds of times in a run of a few hundred microseconds.
#[derive(Clone, Copy)]
pub struct StateVec {
    len: u8,
    data: [f64; MAX_ENTRIES],
}

impl StateVec {
    /// `len` zeros (`len` at most [`MAX_ENTRIES`]; longer is cut to it).
    pub fn zeros(len: usize) -> Self {
        StateVec {
            len: len.min(MAX_ENTRIES) as u8,
            data: [0.0; MAX_ENTRIES],
        }
    }

    /// A copy of `values` (at most [`MAX_ENTRIES`] of them are kept).
    pub fn from_slice(values: &[f64]) -> Self {
        let mut v = StateVec::zeros(values.len());
        let n = v.len as usize;
        v.data[..n].copy_from_slice(&values[..n]);
        v
    }
}

/// The base layout's zero state ([`super::N_STATES`] zeros): what a run with no sample
/// reports.
impl Default for StateVec {
    fn default() -> Self {
        StateVec::zeros(super::N_STATES)
    }
}

impl std::ops::Deref for StateVec {
    type Target = [f64];
    fn deref(&self) -> &[f64] {
        &self.data[..self.len as usize]
    }
}

impl std::ops::DerefMut for StateVec {
    fn deref_mut(&mut self) -> &mut [f64] {
        &mut self.data[..self.len as usize]
    }
}

impl PartialEq for StateVec {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl std::fmt::Debug for StateVec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl Serialize for StateVec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (**self).serialize(s)
    }
}

/// A state vector of exactly `N` entries as an array (`Err` with the vector otherwise).
impl<const N: usize> TryFrom<StateVec> for [f64; N] {
    type Error = StateVec;
    fn try_from(v: StateVec) -> Result<Self, StateVec> {
        <[f64; N]>::try_from(&*v).map_err(|_| v)
    }
}

/// Where each quantity sits in the state vector of one model. Indices of books whose element
/// is off are `None`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Layout {
    /// `q1 − q10` (always 0).
    pub net_charge: usize,
    /// `p11` (always 1).
    pub momentum: usize,
    /// The voltage of each RC pair, V (Thevenin battery).
    pub rc_voltage: [Option<usize>; 2],
    /// Number of dynamic states; the quadratures start here.
    pub states: usize,
    /// Distance, m.
    pub distance: usize,
    /// `∫ max(i_b, 0) dt`, C.
    pub drawn: usize,
    /// `∫ max(−i_b, 0) dt`, C.
    pub regenerated: usize,
    /// Energy in the circuit's resistances, J (docs/MODEL.md §2.4, §8.5–8.6).
    pub e_resistance: usize,
    /// Energy of the motor axle's viscous friction, J.
    pub e_motor_friction: usize,
    /// Energy of the driven axle's viscous friction, J.
    pub e_wheel_friction: usize,
    /// Energy into the brakes, J.
    pub e_brake: usize,
    /// Work against the road load `∫ F v dt`, J.
    pub e_road: Option<usize>,
    /// Energy dissipated in the Thevenin battery's series resistance R0, J.
    pub e_r0: Option<usize>,
    /// Energy dissipated in the RC pairs' resistors, J.
    pub e_rc: Option<usize>,
    /// Energy delivered by the open-circuit voltage `∫ OCV i_b dt`, J.
    pub e_ocv: Option<usize>,
    /// Energy the motor controller passed while limiting the current, J.
    pub e_controller: Option<usize>,
    /// Length of the whole vector.
    pub len: usize,
}

impl Layout {
    /// The layout with `rc_pairs` RC voltages and the books of the elements that are on.
    pub fn new(rc_pairs: usize, road_load: bool, thevenin: bool, current_limit: bool) -> Self {
        let rc_pairs = rc_pairs.min(2);
        let states = 2 + rc_pairs;
        let mut next = states + 7;
        let mut take = |on: bool| {
            on.then(|| {
                next += 1;
                next - 1
            })
        };
        let e_road = take(road_load);
        let e_r0 = take(thevenin);
        let e_rc = take(thevenin && rc_pairs > 0);
        let e_ocv = take(thevenin);
        let e_controller = take(current_limit);
        Layout {
            net_charge: 0,
            momentum: 1,
            rc_voltage: [(rc_pairs > 0).then_some(2), (rc_pairs > 1).then_some(3)],
            states,
            distance: states,
            drawn: states + 1,
            regenerated: states + 2,
            e_resistance: states + 3,
            e_motor_friction: states + 4,
            e_wheel_friction: states + 5,
            e_brake: states + 6,
            e_road,
            e_r0,
            e_rc,
            e_ocv,
            e_controller,
            len: next,
        }
    }

    /// The base model's layout: two states, seven quadratures.
    pub fn base() -> Self {
        Layout::new(0, false, false, false)
    }

    /// Number of quadratures.
    pub fn quadratures(&self) -> usize {
        self.len - self.states
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base_layout_keeps_the_fixed_indices() {
        let l = Layout::base();
        assert_eq!(
            (l.net_charge, l.momentum, l.distance, l.drawn, l.regenerated),
            (
                super::super::NET_CHARGE,
                super::super::MOMENTUM,
                super::super::DISTANCE,
                super::super::DRAWN,
                super::super::REGENERATED
            )
        );
        assert_eq!(l.e_brake, super::super::E_BRAKE);
        assert_eq!(l.len, super::super::N_STATES);
        assert_eq!((l.states, l.quadratures()), (2, 7));
    }

    #[test]
    fn every_element_fits_the_inline_vector() {
        let l = Layout::new(2, true, true, true);
        assert_eq!(l.len, MAX_ENTRIES);
        assert_eq!(l.rc_voltage, [Some(2), Some(3)]);
        assert_eq!(l.distance, 4);
        let books = [l.e_road, l.e_r0, l.e_rc, l.e_ocv, l.e_controller];
        assert_eq!(books, [Some(11), Some(12), Some(13), Some(14), Some(15)]);
        let no_rc = Layout::new(0, false, true, false);
        assert_eq!(
            (no_rc.e_r0, no_rc.e_rc, no_rc.e_ocv),
            (Some(9), None, Some(10))
        );
    }

    #[test]
    fn state_vec_is_a_slice_of_its_length() {
        let mut v = StateVec::from_slice(&[1.0, 2.0, 3.0]);
        assert_eq!(&*v, &[1.0, 2.0, 3.0]);
        v[1] = 5.0;
        assert_eq!(v.len(), 3);
        assert_eq!(v, StateVec::from_slice(&[1.0, 5.0, 3.0]));
        assert_ne!(v, StateVec::from_slice(&[1.0, 5.0]));
        let a: [f64; 3] = v.try_into().unwrap();
        assert_eq!(a, [1.0, 5.0, 3.0]);
        assert!(<[f64; 2]>::try_from(v).is_err());
        assert_eq!(serde_json::to_string(&v).unwrap(), "[1.0,5.0,3.0]");
        assert_eq!(StateVec::default().len(), super::super::N_STATES);
    }
}
