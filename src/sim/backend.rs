//! Which backend integrates a run, and its settings: [`SolverKind`] names a backend, the
//! per-backend settings structs hold what only that backend understands, and
//! [`BackendConfig`] is the validated, concrete configuration a run is built from.
//!
//! Adding a backend: a variant here (kind, settings, config) and its arm in
//! [`integrate`]; the driver, the model and the observers stay as they are.
//!
//! # The `auto` rule
//!
//! [`SolverKind::Auto`], the default, is resolved per scenario and tolerance
//! ([`SolverKind::resolve`]) to the backend that was fastest, meeting the tolerance, on the
//! built-in drives (`benches/stiff.rs`, `sim::simulate` end to end; the numbers are in
//! docs/PERFORMANCE.md):
//!
//! - **Rodas** at every rtol ≥ 1e-10, on every drive. It was the fastest of the three on
//!   both built-in drives from rtol 1e-3 to 1e-10 — level with RK45 on `seed` at 1e-10, 2–4×
//!   ahead of it from 1e-8 up, 35–90× ahead on `full-stop` — with errors against CVODE at
//!   1e-12 within 1.5 rtol. CVODE was never the fastest (2–10× behind Rodas).
//! - **RK45** below rtol 1e-10 on a drive where the brakes never act with the battery cut
//!   off: there nothing can stop the wheels inside the brake's saturation band, the
//!   stiffest mode of the model (|λ| ≈ 1e4 s⁻¹), and RK45's cost stays bounded by the
//!   battery-connected mode at the lowest ratio (|λ| ≈ 370 s⁻¹, about 1500 steps on `seed`);
//!   Rodas' steps grow like rtol^(-1/5) and cost 2.5× more each, and on `seed` at 1e-11 and
//!   1e-12 RK45 was 1.6–1.8× faster.
//! - **Rodas** below 1e-10 on a drive that brakes with the battery cut off (`cutoff =
//!   non-positive` and a negative stick): the car can stop, the wheels enter the band, and
//!   RK45 is held to |hλ| ≲ 3.3 there (`full-stop`: 34 000 RK45 steps, 10–60× slower).
//! - **RK45** at every rtol with stick–slip brakes (`brake_friction = "stick-slip"`, on in
//!   `realistic`): there is no saturation band — a stopped wheel is a stuck mode with p11
//!   held at 0 — so nothing stiff is left, and RK45 takes fewer steps than Rodas at a
//!   quarter of its per-step work (no Jacobian, no LU). On `full-stop` with stick–slip
//!   brakes from rtol 1e-6 to 1e-11: 168–1112 RK45 steps against Rodas' 182–1330, 1.9–2.6×
//!   faster from 1e-7 on; on `realistic` 1.2–1.6× faster from 1e-4 to 1e-10, at equal error
//!   taking RK45 one decade tighter (`evsim study`, medians of 7, load average ~10). The
//!   other elements (road load, Thevenin battery, current limit) leave the band and its
//!   stiffness as they are: with each alone on `full-stop`'s drive RK45 needs 33 900–35 300
//!   steps against Rodas' 370–1460, so the rule above holds for them.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::{BrakeFriction, Mode};
use crate::ode::{
    Counted, DriverOptions, HybridSystem, JacobianSource, Observer, QuadratureControl, SolverError,
    Stats, StepControl, Tolerances, driver,
};
use crate::rk45::{Rk45, Rk45Config};
use crate::rodas::{Rodas, RodasConfig};
use crate::scenario::Scenario;

/// A backend, or [`SolverKind::Auto`]: the fastest one for the scenario and tolerance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SolverKind {
    /// The backend the rule of this module's docs picks for the scenario and tolerance
    /// ([`SolverKind::resolve`]): Rodas, or RK45 at rtol below 1e-10 where the drive cannot
    /// enter the brake's saturation band.
    Auto,
    /// SUNDIALS CVODE: variable-order BDF (or Adams) with Newton and a dense direct linear
    /// solver (feature `sundials`).
    Cvode,
    /// Native Dormand–Prince 5(4), explicit.
    Rk45,
    /// Native Rodas5P, a linearly implicit (Rosenbrock) method of order 5, L-stable.
    Rodas,
}

impl SolverKind {
    /// Every backend, available in this build or not ([`SolverKind::Auto`] names none).
    pub const ALL: [SolverKind; 3] = [SolverKind::Cvode, SolverKind::Rk45, SolverKind::Rodas];

    /// Whether this build has the backend (`auto` always resolves to one it has).
    pub fn available(self) -> bool {
        match self {
            SolverKind::Cvode => cfg!(feature = "sundials"),
            SolverKind::Auto | SolverKind::Rk45 | SolverKind::Rodas => true,
        }
    }

    /// The backends this build has.
    pub fn available_kinds() -> Vec<SolverKind> {
        SolverKind::ALL
            .into_iter()
            .filter(|k| k.available())
            .collect()
    }

    /// The default: [`SolverKind::Auto`].
    pub fn default_kind() -> SolverKind {
        SolverKind::Auto
    }

    /// Another backend of this build than `self`, if there is one (a tolerance study's
    /// default reference, so no backend is judged against itself).
    pub fn other(self) -> Option<SolverKind> {
        SolverKind::available_kinds()
            .into_iter()
            .find(|&k| k != self)
    }

    /// The backend that runs `scenario` at `rtol`: `self`, or for [`SolverKind::Auto`] the
    /// rule of this module's docs.
    pub fn resolve(self, scenario: &Scenario, rtol: f64) -> SolverKind {
        match self {
            SolverKind::Auto if scenario.elements.brake_friction == BrakeFriction::StickSlip => {
                SolverKind::Rk45
            }
            SolverKind::Auto => {
                SolverKind::auto_choice(rtol, brakes_act_with_battery_cut_off(scenario))
            }
            kind => kind,
        }
    }

    /// The rule: RK45 below rtol 1e-10 where the drive cannot enter the brake's saturation
    /// band (`may_enter_band` false), Rodas otherwise.
    pub fn auto_choice(rtol: f64, may_enter_band: bool) -> SolverKind {
        if rtol < AUTO_RK45_BELOW && !may_enter_band {
            SolverKind::Rk45
        } else {
            SolverKind::Rodas
        }
    }

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            SolverKind::Auto => "auto",
            SolverKind::Cvode => "cvode",
            SolverKind::Rk45 => "rk45",
            SolverKind::Rodas => "rodas",
        }
    }
}

/// Below this rtol the auto rule picks RK45 on drives that cannot enter the brake band.
const AUTO_RK45_BELOW: f64 = 1e-10;

/// Whether some segment of the drive has the brakes applied with the battery cut off: the
/// only mode in which nothing opposes the brakes, so the car can stop and the wheels enter
/// the saturation band (with the battery connected, the motor holds the wheels out of it).
fn brakes_act_with_battery_cut_off(scenario: &Scenario) -> bool {
    let (_, t_end) = scenario.horizon();
    scenario.drive_profile().segments(t_end).iter().any(|s| {
        let mode = Mode::new(s.sign, scenario.variants.cutoff);
        mode.brakes_applied && !mode.battery_connected
    })
}

impl std::fmt::Display for SolverKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SolverKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        std::iter::once(SolverKind::Auto)
            .chain(SolverKind::ALL)
            .find(|k| k.name() == s)
            .ok_or_else(|| Error::invalid("solver", s, "must be one of auto, cvode, rk45, rodas"))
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
            SolverKind::Auto => Err(Error::Unsupported(
                "solver 'auto' names a backend only for a scenario and tolerance \
                 (SolverKind::resolve)"
                    .into(),
            )),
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
    /// quadratures: every backend integrates them natively (CVODES through CVodeQuadInit,
    /// RK45 and Rodas with the same stages), under this control.
    pub fn with_quadratures(mut self, control: QuadratureControl) -> Self {
        match &mut self {
            BackendConfig::Rk45(c) => c.quadratures = control,
            BackendConfig::Rodas(c) => c.quadratures = control,
            #[cfg(feature = "sundials")]
            BackendConfig::Cvode(c) => c.quadratures = control,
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
/// size for the system, on the heap otherwise. CVODE integrates them natively too, through
/// CVODES (CVodeQuadInit), outside its Newton system.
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
        // CVODES integrates the quadratures natively (CVodeQuadInit), outside its Newton
        // system, under the error control the configuration names.
        #[cfg(feature = "sundials")]
        BackendConfig::Cvode(c) => {
            let integ = crate::cvode::Cvode::new(Counted::new(system), t0, y0, c)?;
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
