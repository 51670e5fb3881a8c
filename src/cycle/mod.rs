//! Standard drive cycles driven by a speed controller (MODEL.md §11): the traces
//! ([`trace`]), the vehicle ([`vehicle`]), the driver model ([`model`]) and a run with its
//! figures ([`run_cycle`], [`CycleRun`]).

pub mod model;
pub mod trace;
pub mod vehicle;

use serde::Serialize;

pub use model::{Book, CycleModel, DriveMode, LEN};
pub use trace::{BUILTIN_CYCLES, Trace};
pub use vehicle::{Vehicle, city_ev};

use crate::error::{Error, Result};
use crate::ode::observer::{EventView, Observer, PointView, StepView};
use crate::ode::{SolverError, Stats};
use crate::sim::{SimOptions, SolverKind, integrate};

/// The EPA's speed tolerance, m/s (2 mph).
pub const BAND_SPEED: f64 = 0.894_08;
/// The EPA's time tolerance, s.
pub const BAND_TIME: f64 = 1.0;
/// Spacing of the output grid, s.
pub const GRID: f64 = 0.1;

/// One output sample.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct CycleSample {
    /// Time, s.
    pub t: f64,
    /// Reference speed, m/s.
    pub v_ref: f64,
    /// Speed, m/s.
    pub v: f64,
    /// Stick angle, degrees.
    pub theta: f64,
    /// CVT ratio.
    pub ratio: f64,
    /// Armature current, A.
    pub i_a: f64,
    /// Battery current, A (positive discharging).
    pub i_b: f64,
    /// Friction brake torque, N·m.
    pub brake: f64,
    /// State of charge.
    pub soc: f64,
    /// Motor speed, rad/s.
    pub omega_m: f64,
    /// Distance, m.
    pub x: f64,
    /// The driver's mode.
    #[serde(skip)]
    pub mode: DriveMode,
}

/// The figures of a cycle run (MODEL.md §11.6).
#[derive(Debug, Clone, Serialize)]
pub struct CycleSummary {
    /// Cycle and vehicle.
    pub cycle: String,
    /// Vehicle name.
    pub vehicle: String,
    /// Backend.
    pub solver: String,
    /// Relative tolerance.
    pub rtol: f64,
    /// Energy out of the cells ∫ OCV max(i_b, 0) dt, Wh.
    pub energy_out_wh: f64,
    /// Energy regenerated into the cells ∫ OCV max(−i_b, 0) dt, Wh.
    pub energy_regen_wh: f64,
    /// Net energy from the cells, Wh.
    pub energy_net_wh: f64,
    /// Net energy per km driven, Wh/km.
    pub wh_per_km: f64,
    /// Energy the blended brakes took from the wheels, Wh.
    pub braking_wh: f64,
    /// Regenerated energy as a share of the braking energy.
    pub regen_share: f64,
    /// Final SOC.
    pub final_soc: f64,
    /// RMS speed miss over the cycle, m/s (from the integrated ∫ e² dt).
    pub miss_rms: f64,
    /// Largest |v_ref − v| on the grid and at step ends, m/s.
    pub miss_max: f64,
    /// Share of the grid's time outside the EPA band (±2 mph within ±1 s).
    pub outside_band: f64,
    /// Distance driven and the trace's, m.
    pub distance: f64,
    /// The trace's distance, m.
    pub cycle_distance: f64,
    /// Energy balance residual: cells' net energy minus every book and store, J, and relative.
    pub balance_residual_j: f64,
    /// Relative residual.
    pub balance_relative: f64,
    /// Largest motor speed, rad/s.
    pub max_motor_speed: f64,
    /// Events (mode switches) located.
    pub events: u64,
    /// Solver counters.
    pub stats: Stats,
}

/// A finished (or failed) cycle run.
#[derive(Debug, Clone)]
pub struct CycleRun {
    /// Samples: the grid, and every piece start.
    pub samples: Vec<CycleSample>,
    /// The final state.
    pub y: Vec<f64>,
    /// The figures.
    pub summary: CycleSummary,
    /// The failure, if any.
    pub error: Option<SolverError>,
}

struct Recorder {
    samples: Vec<CycleSample>,
    next_grid: u64,
    t0: f64,
    events: u64,
    miss_max: f64,
    max_motor_speed: f64,
}

impl Recorder {
    fn sample(&mut self, m: &CycleModel, t: f64, y: &[f64]) -> Result<(), SolverError> {
        let pt = m
            .point(t, y)
            .map_err(|e| SolverError::invalid("cycle model", t, e.to_string()))?;
        self.miss_max = self.miss_max.max((pt.v_ref - pt.v).abs());
        self.max_motor_speed = self.max_motor_speed.max(pt.omega_m.abs());
        self.samples.push(CycleSample {
            t,
            v_ref: pt.v_ref,
            v: pt.v,
            theta: pt.theta,
            ratio: pt.ratio,
            i_a: pt.i_a,
            i_b: pt.i_b,
            brake: pt.brake,
            soc: pt.soc,
            omega_m: pt.omega_m,
            x: y[Book::Distance as usize],
            mode: m.mode(),
        });
        Ok(())
    }
}

impl Observer<CycleModel> for Recorder {
    fn piece_start(&mut self, at: &PointView<'_, CycleModel>) -> Result<(), SolverError> {
        if at.piece == 0 {
            self.sample(at.system, at.t, at.y)?;
        }
        Ok(())
    }

    fn step(&mut self, s: &StepView<'_, CycleModel>) -> Result<(), SolverError> {
        let mut y = [0.0; LEN];
        loop {
            let tg = self.t0 + self.next_grid as f64 * GRID;
            if tg > s.t || tg <= s.t_start && self.next_grid > 0 {
                if tg <= s.t_start {
                    self.next_grid += 1;
                    continue;
                }
                break;
            }
            s.dense.dense(tg, 0, &mut y)?;
            self.sample(s.system, tg, &y)?;
            self.next_grid += 1;
        }
        // Step ends count for the miss and the motor speed, not as rows.
        let pt = s
            .system
            .point(s.t, s.y())
            .map_err(|e| SolverError::invalid("cycle model", s.t, e.to_string()))?;
        self.miss_max = self.miss_max.max((pt.v_ref - pt.v).abs());
        self.max_motor_speed = self.max_motor_speed.max(pt.omega_m.abs());
        Ok(())
    }

    fn events(&mut self, at: &EventView<'_, CycleModel>) -> Result<(), SolverError> {
        self.events += at.events.len() as u64;
        Ok(())
    }
}

/// The EPA band at `t`: the trace's least and greatest speed within ±1 s, ∓ 2 mph.
pub fn band(trace: &Trace, t: f64) -> (f64, f64) {
    let (a, b) = (t - BAND_TIME, t + BAND_TIME);
    let mut lo = trace.speed_at(a).min(trace.speed_at(b));
    let mut hi = trace.speed_at(a).max(trace.speed_at(b));
    let from = trace.t.partition_point(|&tk| tk < a);
    for k in from..trace.t.len() {
        if trace.t[k] > b {
            break;
        }
        lo = lo.min(trace.v[k]);
        hi = hi.max(trace.v[k]);
    }
    ((lo - BAND_SPEED).max(0.0), hi + BAND_SPEED)
}

/// The backend that drives a cycle: the one named, or for [`SolverKind::Auto`] RK45. A trace
/// restarts the integration at every sample (1 s apart), which caps every backend's step
/// and costs a one-step explicit method nothing, and nothing on a cycle is stiff enough to
/// bound RK45 (on UDDS at rtol 1e-8 it takes 6239 steps, Rodas 6151); so RK45 is the
/// fastest at every tolerance measured (docs/PERFORMANCE.md, "Drive cycles") and the most
/// accurate on the trace miss.
pub fn resolve(solver: SolverKind) -> SolverKind {
    match solver {
        SolverKind::Auto => SolverKind::Rk45,
        kind => kind,
    }
}

/// Drive `trace` with `vehicle` under `options` (solver, tolerances, budgets).
pub fn run_cycle(vehicle: Vehicle, trace: Trace, options: &SimOptions) -> Result<CycleRun> {
    // Every book of a cycle is a figure the report reads (energies, Wh/km, the balance), so
    // every one is in the error test with the states' atol.
    let atol = options.atol.unwrap_or(options.rtol);
    let options = &SimOptions {
        solver: resolve(options.solver),
        ..options.clone()
    };
    let config = options
        .validate()?
        .with_quadratures(crate::ode::QuadratureControl::On(
            crate::ode::AbsTol::Scalar(atol),
        ));
    let model = CycleModel::new(vehicle, trace);
    let y0 = model.initial_state();
    let t0 = model.trace().t[0];
    let rows = (model.trace().span().1 - t0) / GRID + 2.0;
    let limit = options.max_rows.unwrap_or(u64::MAX) as f64;
    if rows > limit {
        return Err(Error::invalid(
            "cycle",
            crate::scenario::sanitize(&model.trace().name),
            format!(
                "lasts {} s: {rows:.0} rows on the {GRID} s grid, more than --max-rows {limit}",
                model.trace().span().1 - t0
            ),
        ));
    }
    let expected = rows as usize;
    let mut rec = Recorder {
        samples: Vec::with_capacity(expected),
        next_grid: 0,
        t0,
        events: 0,
        miss_max: 0.0,
        max_motor_speed: 0.0,
    };
    let driver = crate::ode::DriverOptions {
        event_time_tol: options.event_time_tol,
        max_steps: options.max_steps,
        max_events: options.max_events,
    };
    let summary_model = model.clone();
    let out = integrate(&config, model, &y0, &driver, &mut [&mut rec]).map_err(Error::Solver)?;
    let y = out.y.clone();
    let summary = summarize(&summary_model, &y, &rec, &out.stats, options);
    Ok(CycleRun {
        samples: rec.samples,
        y,
        summary,
        error: out.error,
    })
}

fn summarize(
    m: &CycleModel,
    y: &[f64],
    rec: &Recorder,
    stats: &Stats,
    options: &SimOptions,
) -> CycleSummary {
    let v = m.vehicle();
    let b = |k: Book| y[k as usize];
    let wh = 1.0 / 3600.0;
    let net = b(Book::OcvOut) - b(Book::OcvIn);
    let p11 = y[model::MOMENTUM];
    let ke = p11 * p11 / (2.0 * v.params.mass);
    let v1 = y[model::RC_VOLTAGE];
    let accounted = ke
        + b(Book::Armature)
        + b(Book::Friction)
        + b(Book::Brake)
        + b(Book::Road)
        + b(Book::R0)
        + b(Book::Rc)
        + 0.5 * v.c1 * v1 * v1;
    let trace = m.trace();
    let (t0, t1) = trace.span();
    let outside = rec
        .samples
        .iter()
        .filter(|s| {
            let (lo, hi) = band(trace, s.t);
            s.v < lo || s.v > hi
        })
        .count();
    let distance = b(Book::Distance);
    let soc = v.soc0 - y[model::NET_CHARGE] / v.capacity;
    CycleSummary {
        cycle: trace.name.clone(),
        vehicle: v.name.clone(),
        solver: match options.solver {
            SolverKind::Auto => format!("{} (auto)", resolve(SolverKind::Auto)),
            kind => kind.to_string(),
        },
        rtol: options.rtol,
        energy_out_wh: b(Book::OcvOut) * wh,
        energy_regen_wh: b(Book::OcvIn) * wh,
        energy_net_wh: net * wh,
        wh_per_km: net * wh / (distance / 1000.0),
        braking_wh: b(Book::Braking) * wh,
        regen_share: b(Book::OcvIn) / b(Book::Braking),
        final_soc: soc,
        miss_rms: (b(Book::MissSquared) / (t1 - t0)).sqrt(),
        miss_max: rec.miss_max,
        outside_band: outside as f64 / rec.samples.len().max(1) as f64,
        distance,
        cycle_distance: trace.distance(),
        balance_residual_j: net - accounted,
        balance_relative: (net - accounted) / b(Book::OcvOut).max(f64::MIN_POSITIVE),
        max_motor_speed: rec.max_motor_speed,
        events: rec.events,
        stats: stats.clone(),
    }
}
