pub mod ode;
#[cfg(feature = "sundials")]
pub mod cvode;
pub mod rk45;
pub mod reference;
