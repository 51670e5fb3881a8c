//! The observers a simulation runs with. Each is one output; adding an output is adding a
//! file here and passing the observer to the driver in [`crate::sim::simulate`].

mod dense;
mod event_log;
mod peaks;
mod sensitivities;
mod trajectory;

pub use dense::DenseOutput;
pub use event_log::EventLog;
pub use peaks::{Peak, Peaks};
pub use sensitivities::{SensitivityHistory, SensitivityRecorder};
pub use trajectory::Trajectory;
