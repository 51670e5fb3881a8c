//! Which backend integrates a run, and its settings: [`SolverKind`] names a backend, the
//! per-backend settings structs hold what only that backend understands, and
//! [`BackendConfig`] is the validated, concrete configuration a run is built from.
//!
//! Adding a backend: a variant here (kind, settings, config) and its arm in
//! [`integrate`]; the driver, the model and the observers stay as they are.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::ode::{
    Counted, DriverOptions, HybridSystem, JacobianSource, Observer, QuadratureControl, SolverError,
    Stats, StepControl, Tolerances, driver,
};
use crate::rk45::{Rk45, Rk45Config};
use crate::rodas::{Rodas, RodasConfig};

/// A backend.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// SUNDIALS CVODE: variable-order BDF (or Adams) with Newton and a dense direct linear
    /// solver (feature `sundials`).
    Cvode,
    /// Native Dormand–Prince 5(4), explicit.
    Rk45,
    /// Native Rodas5P, a linearly implicit (Rosenbrock) method of order 5, L-stable.
    Rodas,
}

impl SolverKind {
    /// Every backend, available in this build or not.
    pub const ALL: [SolverKind; 3] = [SolverKind::Cvode, SolverKind::Rk45, SolverKind::Rodas];

    /// Whether this build has the backend.
    pub fn available(self) -> bool {
        match self {
            SolverKind::Cvode => cfg!(feature = "sundials"),
            SolverKind::Rk45 | SolverKind::Rodas => true,
        }
    }

    /// The backends this build has.
    pub fn available_kinds() -> Vec<SolverKind> {
        SolverKind::ALL
            .into_iter()
            .filter(|k| k.available())
            .collect()
    }

    /// The default backend of this build.
    pub fn default_kind() -> SolverKind {
        if SolverKind::Cvode.available() {
            SolverKind::Cvode
        } else {
            SolverKind::Rk45
        }
    }

    /// Another backend of this build than `self`, if there is one (a tolerance study's
    /// default reference, so no backend is judged against itself).
    pub fn other(self) -> Option<SolverKind> {
        SolverKind::available_kinds()
            .into_iter()
            .find(|&k| k != self)
    }

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Cvode => "cvode",
            SolverKind::Rk45 => "rk45",
            SolverKind::Rodas => "rodas",
        }
    }
}

impl std::fmt::Display for SolverKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SolverKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        SolverKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| Error::invalid("solver", s, "must be one of cvode, rk45, rodas"))
    }
}

/// CVODE's linear multistep family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MultistepMethod {
    /// Backward differentiation formulas, orders 1–5: for stiff problems.
    #[default]
    Bdf,
    /// Adams–Moulton, orders 1–12: for non-stiff problems.
    Adams,
}

/// What only CVODE understands.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CvodeSettings {
    /// BDF or Adams.
    pub method: MultistepMethod,
    /// Highest method order (`None`: 5 for BDF, 12 for Adams).
    pub max_order: Option<u32>,
    /// The Newton iteration's Jacobian.
    pub jacobian: JacobianSource,
}

/// What only the RK45 backend understands: its step-size controller (Hairer's defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rk45Settings {
    /// Safety factor of the step-size prediction.
    pub safety: f64,
    /// Lower bound of `h_new / h`.
    pub fac_min: f64,
    /// Upper bound of `h_new / h`.
    pub fac_max: f64,
    /// Lund stabilisation exponent β of the PI controller.
    pub beta: f64,
    /// Run DOPRI5's stiffness test every this many accepted steps; 0 turns it off.
    pub stiffness_check_interval: u64,
}

impl Default for Rk45Settings {
    fn default() -> Self {
        let c = Rk45Config::default();
        Rk45Settings {
            safety: c.safety,
            fac_min: c.fac_min,
            fac_max: c.fac_max,
            beta: c.beta,
            stiffness_check_interval: c.stiffness_check_interval,
        }
    }
}

/// What only the Rodas backend understands: its step-size controller (`rodas.f`'s defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RodasSettings {
    /// Safety factor of the step-size prediction.
    pub safety: f64,
    /// Lower bound of `h_new / h`.
    pub fac_min: f64,
    /// Upper bound of `h_new / h`.
    pub fac_max: f64,
    /// Gustafsson's predictive controller on accepted steps.
    pub predictive: bool,
}

impl Default for RodasSettings {
    fn default() -> Self {
        let c = RodasConfig::default();
        RodasSettings {
            safety: c.safety,
            fac_min: c.fac_min,
            fac_max: c.fac_max,
            predictive: c.predictive,
        }
    }
}

/// Step-size limits every backend honours. `None`: the backend's default.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StepLimits {
    /// First step to try after each (re)start, s.
    pub initial: Option<f64>,
    /// Smallest step allowed, s.
    pub min: Option<f64>,
    /// Largest step allowed, s.
    pub max: Option<f64>,
}

/// The concrete configuration of one backend, validated, as a run is built from it.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum BackendConfig {
    /// CVODE.
    #[cfg(feature = "sundials")]
    Cvode(crate::cvode::CvodeConfig),
    /// RK45.
    Rk45(Rk45Config),
    /// Rodas5P.
    Rodas(RodasConfig),
}

/// The settings of every backend, of which a run uses its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BackendSettings<'a> {
    /// CVODE's.
    pub cvode: &'a CvodeSettings,
    /// RK45's.
    pub rk45: &'a Rk45Settings,
    /// Rodas's.
    pub rodas: &'a RodasSettings,
}

impl BackendConfig {
    /// Build and validate the configuration of `kind` for a system of `dim` states.
    pub fn new(
        kind: SolverKind,
        tolerances: Tolerances,
        limits: StepLimits,
        settings: BackendSettings<'_>,
        dim: usize,
    ) -> Result<Self> {
        let BackendSettings { cvode, rk45, rodas } = settings;
        tolerances.validate(dim)?;
        let step = StepControl {
            max_steps: None,
            initial_step: limits.initial,
            min_step: limits.min,
            max_step: limits.max,
        };
        step.validate()?;
        match kind {
            SolverKind::Rodas => Ok(BackendConfig::Rodas(RodasConfig {
                tolerances,
                step,
                safety: rodas.safety,
                fac_min: rodas.fac_min,
                fac_max: rodas.fac_max,
                predictive: rodas.predictive,
                quadratures: QuadratureControl::Off,
            })),
            SolverKind::Rk45 => {
                let config = Rk45Config {
                    tolerances,
                    step,
                    safety: rk45.safety,
                    fac_min: rk45.fac_min,
                    fac_max: rk45.fac_max,
                    beta: rk45.beta,
                    stiffness_check_interval: rk45.stiffness_check_interval,
                    quadratures: QuadratureControl::Off,
                };
                Ok(BackendConfig::Rk45(config))
            }
            #[cfg(feature = "sundials")]
            SolverKind::Cvode => {
                use crate::cvode::{CvodeConfig, Method};
                let config = CvodeConfig {
                    method: match cvode.method {
                        MultistepMethod::Bdf => Method::Bdf,
                        MultistepMethod::Adams => Method::Adams,
                    },
                    tolerances,
                    jacobian: cvode.jacobian,
                    step,
                    max_order: cvode.max_order,
                    ..CvodeConfig::default()
                };
                Ok(BackendConfig::Cvode(config))
            }
            #[cfg(not(feature = "sundials"))]
            SolverKind::Cvode => Err({
                let _ = cvode;
                Error::Unsupported(
                "solver 'cvode' is not in this build (built without the `sundials` feature); use --solver rk45"
                    .into(),
            )
            }),
        }
    }

    /// The same configuration with `control` as the error control of the system's
    /// quadratures, on the backends that integrate them natively (RK45, Rodas). CVODE
    /// integrates quadratures as states, under its error test, and ignores it.
    pub fn with_quadratures(mut self, control: QuadratureControl) -> Self {
        match &mut self {
            BackendConfig::Rk45(c) => c.quadratures = control,
            BackendConfig::Rodas(c) => c.quadratures = control,
            #[cfg(feature = "sundials")]
            BackendConfig::Cvode(_) => {}
        }
        self
    }

    /// Which backend.
    pub fn kind(&self) -> SolverKind {
        match self {
            #[cfg(feature = "sundials")]
            BackendConfig::Cvode(_) => SolverKind::Cvode,
            BackendConfig::Rk45(_) => SolverKind::Rk45,
            BackendConfig::Rodas(_) => SolverKind::Rodas,
        }
    }
}

/// Where a run ended: its counters, and the state where it finished or failed.
#[derive(Debug, Clone)]
pub struct Integration {
    /// Counters of the whole run.
    pub stats: Stats,
    /// Time reached.
    pub t: f64,
    /// State there.
    pub y: Vec<f64>,
    /// The failure, if the run did not reach the end of its schedule.
    pub error: Option<SolverError>,
}

/// Integrate `system` over its schedule from `y0` (the states, then the quadratures) on the
/// configured backend, with `observers` watching. A backend that cannot even start is an
/// `Err`; a failure on the way comes back inside the [`Integration`], with the counters and
/// the point reached.
///
/// RK45 and Rodas integrate the system's quadratures natively (their error control as the
/// configuration says), on fixed-size storage where [`crate::storage::fixed_size_for`] has a
/// size for the system, on the heap otherwise. CVODE has no native quadratures yet: it
/// integrates them as states ([`Counted::with_quadratures_as_states`]), under its error
/// test like the states.
pub fn integrate<S: HybridSystem>(
    config: &BackendConfig,
    system: S,
    y0: &[f64],
    options: &DriverOptions,
    observers: &mut [&mut dyn Observer<S>],
) -> std::result::Result<Integration, SolverError> {
    let t0 = *system
        .schedule()
        .first()
        .ok_or_else(|| SolverError::invalid("schedule", "(empty)", "needs a start and an end"))?;
    let (n, nq) = (system.dim(), system.num_quadratures());
    if y0.len() != n + nq {
        return Err(SolverError::invalid(
            "y0",
            format!("{} values", y0.len()),
            format!("needs {} (states, then quadratures)", n + nq),
        ));
    }
    match config {
        BackendConfig::Rk45(c) => {
            let system = Counted::new(system);
            on_storage!(n, nq, Store => {
                let integ = Rk45::<_, Store>::with_storage(system, t0, y0, c)?;
                Ok(run_on(integ, options, observers))
            })
        }
        BackendConfig::Rodas(c) => {
            let system = Counted::new(system);
            on_storage!(n, nq, Store => {
                let integ = Rodas::<_, Store>::with_storage(system, t0, y0, c)?;
                Ok(run_on(integ, options, observers))
            })
        }
        #[cfg(feature = "sundials")]
        BackendConfig::Cvode(c) => {
            let system = Counted::with_quadratures_as_states(system);
            let integ = crate::cvode::Cvode::new(system, t0, y0, c)?;
            Ok(run_on(integ, options, observers))
        }
    }
}

/// Run `$body` with `$store` the storage a native integrator of `$n` states and `$nq`
/// quadratures uses: the fixed-size one [`crate::storage::fixed_size_for`] names (arrays
/// whose lengths are constants the compiler unrolls for), else [`Heap`].
macro_rules! on_storage {
    ($n:expr, $nq:expr, $store:ident => $body:expr) => {
        on_storage!(@sizes $n, $nq, $store => $body;
            (1, 1) (2, 2) (3, 3) (4, 4) (5, 5) (6, 6) (7, 7) (8, 8) (9, 9) (10, 10) (11, 11)
            (12, 12)
            (1, 5) (1, 9) (1, 13) (2, 6) (2, 10) (2, 14) (3, 7) (3, 11) (3, 15) (4, 8) (4, 12)
            (4, 16))
    };
    (@sizes $n:expr, $nq:expr, $store:ident => $body:expr; $(($s:literal, $w:literal))*) => {
        match crate::storage::fixed_size_for($n, $nq) {
            $(Some(($s, $w)) => {
                type $store = crate::storage::Fixed<$s, $w>;
                $body
            })*
            _ => {
                type $store = crate::storage::Heap;
                $body
            }
        }
    };
}
use on_storage;

fn run_on<I, S>(
    mut integ: I,
    options: &DriverOptions,
    observers: &mut [&mut dyn Observer<S>],
) -> Integration
where
    I: crate::ode::Integrator<Problem = Counted<S>>,
    S: HybridSystem,
{
    let mut stats = Stats::default();
    let result = driver::run(&mut integ, options, observers, &mut stats);
    let (t, y) = (integ.t(), integ.y().to_vec());
    Integration {
        stats,
        t,
        y,
        error: result.err(),
    }
}
