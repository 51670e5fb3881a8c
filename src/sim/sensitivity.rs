//! Which parameters a drive's results depend on, and how strongly: forward sensitivities of
//! six results to the scenario's parameters, integrated by CVODES beside the drive.
//!
//! The run is [`super::simulate`]'s — the same model, schedule, events and restarts — on
//! CVODE built with sensitivities ([`crate::cvode::Cvode::with_sensitivities`], the
//! simultaneous corrector, the model's analytic sensitivity right-hand sides, the
//! sensitivities in the error test with CVODES' estimated tolerances: rtol, and atol / |p|).
//! The results are the state and books at the end, and the speed where the top speed is
//! located (`dv/dt = 0` there, so its sensitivity is the speed's).

use serde::Serialize;

use crate::error::{Error, Result};
use crate::model::{PARAMETER_NAMES, parameter_index};
use crate::ode::Stats;
use crate::scenario::Scenario;

use super::SimOptions;
pub use super::observers::SensitivityHistory;

/// The results whose sensitivities are computed, in this order.
pub const SENSITIVITY_OUTPUTS: [&str; 6] = [
    "net_charge_drawn",
    "charge_drawn",
    "charge_regenerated",
    "distance",
    "final_speed",
    "top_speed",
];

/// One result of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OutputValue {
    /// One of [`SENSITIVITY_OUTPUTS`].
    pub name: &'static str,
    /// Its value Y (C, m, m/s).
    pub value: f64,
    /// When: the end of the run, or the top speed's time.
    pub t: f64,
}

/// The sensitivity of one result to one parameter.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Sensitivity {
    /// The result, one of [`SENSITIVITY_OUTPUTS`].
    pub output: &'static str,
    /// The parameter, a scenario file's key.
    pub parameter: &'static str,
    /// dY/dp, in the result's unit per the parameter's.
    pub value: f64,
    /// p/Y · dY/dp, dimensionless; `None` where |Y| is within the run's absolute tolerance
    /// of 0 (no digit of Y is significant: the full stop's final speed, 1e-46 m/s).
    pub normalized: Option<f64>,
}

/// The sensitivities of a run's results ([`sensitivities`]).
#[derive(Debug, Clone, Serialize)]
pub struct Sensitivities {
    /// Scenario name.
    pub scenario: String,
    /// Relative tolerance of the run.
    pub rtol: f64,
    /// Absolute tolerance of the run, in the states' units (C, kg·m/s, m): what it resolves
    /// of a charge or the distance.
    pub atol: f64,
    /// What the run resolves of a speed: the momentum's absolute tolerance over the mass, m/s.
    pub speed_atol: f64,
    /// The parameters, as asked for, and their values.
    pub parameters: Vec<(&'static str, f64)>,
    /// The results.
    pub outputs: Vec<OutputValue>,
    /// Every (result, parameter) pair: results in [`SENSITIVITY_OUTPUTS`]' order, parameters
    /// in the order asked for.
    pub sensitivities: Vec<Sensitivity>,
    /// The speed and battery charge and their sensitivities on the output grid.
    pub history: Vec<SensitivityHistory>,
    /// Solver counters of the run; every model evaluation counted.
    pub stats: Stats,
    /// Sensitivity right-hand sides evaluated (one per parameter and point), states' and
    /// books' together.
    pub sensitivity_evals: u64,
}

impl Sensitivities {
    /// The result `output`'s value.
    pub fn output(&self, output: &str) -> Option<f64> {
        self.outputs
            .iter()
            .find(|o| o.name == output)
            .map(|o| o.value)
    }

    /// The sensitivity of `output` to `parameter`.
    pub fn get(&self, output: &str, parameter: &str) -> Option<&Sensitivity> {
        self.sensitivities
            .iter()
            .find(|s| s.output == output && s.parameter == parameter)
    }

    /// Every sensitivity, the largest |normalized| first (those without one last).
    pub fn ranked(&self) -> Vec<&Sensitivity> {
        let mut all: Vec<&Sensitivity> = self.sensitivities.iter().collect();
        let key = |s: &Sensitivity| s.normalized.map_or(-1.0, f64::abs);
        all.sort_by(|a, b| key(b).total_cmp(&key(a)));
        all
    }
}

/// The parameters named, as model indices: known names, each once, at least one.
pub fn parameter_indices(names: &[&str]) -> Result<Vec<usize>> {
    if names.is_empty() {
        return Err(Error::invalid(
            "parameters",
            "(none)",
            "name at least one (or all)",
        ));
    }
    let mut indices = Vec::with_capacity(names.len());
    for name in names {
        let j = parameter_index(name).ok_or_else(|| {
            Error::invalid(
                "parameter",
                crate::scenario::sanitize(name),
                format!("must be one of {}", PARAMETER_NAMES.join(", ")),
            )
        })?;
        if indices.contains(&j) {
            return Err(Error::invalid("parameter", name, "is named twice"));
        }
        indices.push(j);
    }
    Ok(indices)
}

/// The sensitivities of [`SENSITIVITY_OUTPUTS`] to the parameters `params` (a scenario
/// file's keys; [`PARAMETER_NAMES`] for all) for a run of `scenario` with `options` on CVODE
/// (the only backend that integrates sensitivities; `options.solver` must name it), on the
/// case study's model: a scenario with any element of MODEL.md §8 on (road load, a Thevenin
/// battery, a current limit, stick-slip brakes) is refused.
///
/// ```
/// use evsim::model::PARAMETER_NAMES;
/// use evsim::scenario::Scenario;
/// use evsim::sim::{sensitivities, SimOptions, SolverKind};
///
/// # if !SolverKind::Cvode.available() { return Ok(()); }
/// let options = SimOptions::new(SolverKind::Cvode, 1e-8);
/// let s = sensitivities(&Scenario::seed(), &options, &["mass", "brake_torque"])?;
/// // A heavier vehicle draws more charge to reach its speeds...
/// let d = s.get("charge_drawn", "mass").unwrap();
/// assert!(d.value > 0.0);
/// println!("{:+.3} C per kg, {:+.3} normalised", d.value, d.normalized.unwrap());
/// // ...and in the seed drive the brakes never lock, so the top speed, reached before
/// // braking, does not depend on their torque at all.
/// assert_eq!(s.get("top_speed", "brake_torque").unwrap().value, 0.0);
/// # let all = sensitivities(&Scenario::seed(), &options, &PARAMETER_NAMES)?;
/// # assert_eq!(all.sensitivities.len(), 6 * 12);
/// # Ok::<(), evsim::Error>(())
/// ```
pub fn sensitivities(
    scenario: &Scenario,
    options: &SimOptions,
    params: &[&str],
) -> Result<Sensitivities> {
    let indices = parameter_indices(params)?;
    if !scenario.elements.all_off() {
        // The analytic ∂f/∂p covers the case study's equations; the elements' own
        // parameters and states (road load, RC pairs, limits, stick-slip) have none yet.
        return Err(Error::Unsupported(format!(
            "sensitivities cover the case study's model only, and scenario '{}' switches on {} (set them off in the scenario file)",
            crate::scenario::sanitize(&scenario.name),
            scenario.elements.describe()
        )));
    }
    if options.solver != super::SolverKind::Cvode {
        return Err(Error::invalid(
            "solver",
            options.solver,
            "sensitivities are integrated by CVODE only",
        ));
    }
    let backend = options.validate()?;
    run(scenario, options, backend, indices)
}

#[cfg(not(feature = "sundials"))]
fn run(
    _scenario: &Scenario,
    _options: &SimOptions,
    _backend: super::BackendConfig,
    _indices: Vec<usize>,
) -> Result<Sensitivities> {
    Err(Error::Unsupported(
        "sensitivities need the CVODE backend, which this build does not have (built without the `sundials` feature)".into(),
    ))
}

#[cfg(feature = "sundials")]
fn run(
    scenario: &Scenario,
    options: &SimOptions,
    backend: super::BackendConfig,
    indices: Vec<usize>,
) -> Result<Sensitivities> {
    use crate::cvode::{Cvode, SensitivityConfig};
    use crate::model::{DISTANCE, DRAWN, EvModel, N_STATES, NET_CHARGE, REGENERATED};
    use crate::ode::{Counted, driver};

    use super::observers::SensitivityRecorder;

    let super::BackendConfig::Cvode(config) = backend else {
        return Err(Error::Unsupported(
            "sensitivities need the CVODE backend".into(),
        ));
    };
    let (t0, t_end) = scenario.horizon();
    let model = EvModel::with_horizon(
        scenario.params.clone(),
        scenario.variants,
        scenario.drive_profile(),
        t_end,
    )?;
    let values = scenario.params.named_values();
    let y0 = model.initial_state();
    let sens_config = SensitivityConfig {
        parameters: indices.clone(),
        ..SensitivityConfig::default()
    };
    let mut integ = Cvode::with_sensitivities(Counted::new(model), t0, &y0, &config, &sens_config)?;
    let mut recorder = SensitivityRecorder::new(indices.clone(), N_STATES, t0, options.output_step);
    let mut stats = Stats::default();
    driver::run(
        &mut integ,
        &options.driver_options(),
        &mut [&mut recorder],
        &mut stats,
    )?;
    let counts = crate::ode::Integrator::problem(&integ).counts();
    let Some((t_final, y, rows)) = recorder
        .end()
        .map(|(t, y, rows)| (t, y.to_vec(), rows.to_vec()))
    else {
        return Err(Error::Unsupported(
            "the run ended without a final point".into(),
        ));
    };
    let model = crate::ode::Integrator::problem(&integ).inner();
    let top = recorder.top_speed();
    let v_final = model.speed(&y);
    let outputs = vec![
        OutputValue {
            name: SENSITIVITY_OUTPUTS[0],
            value: y[NET_CHARGE],
            t: t_final,
        },
        OutputValue {
            name: SENSITIVITY_OUTPUTS[1],
            value: y[DRAWN],
            t: t_final,
        },
        OutputValue {
            name: SENSITIVITY_OUTPUTS[2],
            value: y[REGENERATED],
            t: t_final,
        },
        OutputValue {
            name: SENSITIVITY_OUTPUTS[3],
            value: y[DISTANCE],
            t: t_final,
        },
        OutputValue {
            name: SENSITIVITY_OUTPUTS[4],
            value: v_final,
            t: t_final,
        },
        OutputValue {
            name: SENSITIVITY_OUTPUTS[5],
            value: top.value,
            t: top.t,
        },
    ];
    // What the run resolves of each result: the absolute tolerance of its state (the
    // momentum's for the speeds).
    let atol = options.atol.unwrap_or(options.rtol);
    let speed_atol = atol / model.params().mass;
    let resolution = [atol, atol, atol, atol, speed_atol, speed_atol];
    let mut entries = Vec::with_capacity(outputs.len() * indices.len());
    for (o, out) in outputs.iter().enumerate() {
        for (k, &j) in indices.iter().enumerate() {
            let row = &rows[k * N_STATES..(k + 1) * N_STATES];
            let value = match o {
                0 => row[NET_CHARGE],
                1 => row[DRAWN],
                2 => row[REGENERATED],
                3 => row[DISTANCE],
                4 => model.speed_sensitivity(v_final, row, j),
                _ => recorder.top_speed_sensitivities()[k],
            };
            let p = values[j].1;
            entries.push(Sensitivity {
                output: out.name,
                parameter: PARAMETER_NAMES[j],
                value,
                normalized: (out.value.abs() > resolution[o]).then(|| p / out.value * value),
            });
        }
    }
    Ok(Sensitivities {
        scenario: scenario.name.clone(),
        rtol: options.rtol,
        atol,
        speed_atol,
        parameters: indices
            .iter()
            .map(|&j| (PARAMETER_NAMES[j], values[j].1))
            .collect(),
        outputs,
        sensitivities: entries,
        history: recorder.into_history(),
        stats,
        sensitivity_evals: counts.sensitivity_rhs + counts.quadrature_sensitivity_rhs,
    })
}
