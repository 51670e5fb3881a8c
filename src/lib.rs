pub mod ode;
#[cfg(feature = "sundials")]
pub mod cvode;
