//! `evsim cycle`: drive a standard cycle with the speed controller (MODEL.md §11).

use std::path::PathBuf;

use clap::Args;
use evsim::cycle::{CycleRun, Trace, Vehicle, run_cycle};
use evsim::report::Short;

use super::args::SolverArgs;
use super::output::emit;
use super::{CliResult, Failure, json, prepare_outputs, sim_options};

#[derive(Debug, Args)]
pub struct CycleArgs {
    /// Built-in cycle (udds, hwfet, us06, wltc_3b) or a CSV trace (MODEL.md §11.1).
    #[arg(long, default_value = "udds", value_name = "NAME|FILE.csv")]
    pub cycle: String,
    /// Built-in vehicle (city-ev) or a scenario file with road load, a Thevenin battery of
    /// one RC pair and both current limits.
    #[arg(long, default_value = "city-ev", value_name = "NAME|FILE.toml")]
    pub vehicle: String,
    #[command(flatten)]
    pub solver: SolverArgs,
    /// Write the trajectory on a 0.1 s grid (units in the header).
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Draw the trace against the achieved speed, the stick and ratio, the currents and the
    /// SOC into one SVG file.
    #[arg(long, value_name = "FILE.svg")]
    pub plot: Option<PathBuf>,
    /// Print one JSON object instead of the summary.
    #[arg(long)]
    pub json: bool,
}

pub fn cycle_cmd(a: CycleArgs) -> CliResult {
    let options = sim_options(&a.solver)?;
    let trace = Trace::load(&a.cycle)?;
    let vehicle = Vehicle::load(&a.vehicle)?;
    let inputs = super::existing_files(&[a.cycle.as_str(), a.vehicle.as_str()]);
    let outs = prepare_outputs(
        &[("--csv", a.csv.as_deref()), ("--plot", a.plot.as_deref())],
        &inputs,
    )?;
    super::svg_only(a.plot.as_deref())?;
    let run = run_cycle(vehicle, trace, &options)?;
    if let Some(Some(out)) = outs.first() {
        out.write_bytes(csv(&run).as_bytes())?;
    }
    if let Some(Some(out)) = outs.get(1) {
        out.write_bytes(plot(&run)?.as_bytes())?;
    }
    if let Some(e) = &run.error {
        return Err(Failure {
            code: 1,
            message: format!("the cycle run failed: {e}"),
        });
    }
    if a.json {
        emit(&(json(&run.summary)? + "\n"))
    } else {
        emit(&human(&run))
    }
}

fn plot(run: &CycleRun) -> Result<String, Failure> {
    let series = |f: fn(&evsim::cycle::CycleSample) -> f64| -> Vec<(f64, f64)> {
        run.samples.iter().map(|s| (s.t, f(s))).collect()
    };
    let s = &run.summary;
    let title = format!(
        "{} with {}: {:.1} Wh/km, {:.2} % outside the band",
        s.cycle,
        s.vehicle,
        s.wh_per_km,
        100.0 * s.outside_band
    );
    let panels = vec![
        (
            "speed",
            "m/s",
            vec![
                ("trace", series(|x| x.v_ref)),
                ("achieved", series(|x| x.v)),
            ],
        ),
        ("stick angle", "deg", vec![("stick", series(|x| x.theta))]),
        ("CVT ratio", "-", vec![("ratio", series(|x| x.ratio))]),
        (
            "current",
            "A",
            vec![
                ("armature", series(|x| x.i_a)),
                ("battery (discharging)", series(|x| x.i_b)),
            ],
        ),
        ("state of charge", "-", vec![("SOC", series(|x| x.soc))]),
    ];
    evsim::plot::panels_svg(&title, &panels).map_err(super::internal)
}

fn csv(run: &CycleRun) -> String {
    let mut s = String::from(
        "t [s],v_ref [m/s],speed [m/s],stick_angle [deg],gear_ratio [-],motor_current [A],battery_current [A],brake_torque [N*m],state_of_charge [-],motor_speed [rad/s],distance [m],mode\n",
    );
    for r in &run.samples {
        s.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.t,
            r.v_ref,
            r.v,
            r.theta,
            r.ratio,
            r.i_a,
            -r.i_b,
            r.brake,
            r.soc,
            r.omega_m,
            r.x,
            r.mode.name()
        ));
    }
    s
}

fn human(run: &CycleRun) -> String {
    let s = &run.summary;
    let st = &s.stats;
    format!(
        "cycle {} with {} ({} at rtol {})\n\
         energy from the battery  {:.1} Wh out, {:.1} Wh regenerated, {:.1} Wh net\n\
         consumption              {:.1} Wh/km\n\
         regeneration             {:.1} % of the {:.1} Wh the brakes took from the wheels\n\
         final SOC                {:.4}\n\
         trace miss               RMS {:.2e} m/s, max {:.2e} m/s, {:.2} % of the time outside the band (2 mph, 1 s)\n\
         distance                 {:.1} m of the cycle's {:.1} m ({:+.3} %)\n\
         energy balance           residual {:.3e} J ({:.2e} relative)\n\
         top motor speed          {:.0} rad/s\n\
         solver                   {} steps, {} restarts, {} events, {} RHS evaluations\n",
        s.cycle,
        s.vehicle,
        s.solver,
        Short(s.rtol),
        s.energy_out_wh,
        s.energy_regen_wh,
        s.energy_net_wh,
        s.wh_per_km,
        100.0 * s.regen_share,
        s.braking_wh,
        s.final_soc,
        s.miss_rms,
        s.miss_max,
        100.0 * s.outside_band,
        s.distance,
        s.cycle_distance,
        100.0 * (s.distance / s.cycle_distance - 1.0),
        s.balance_residual_j,
        s.balance_relative,
        s.max_motor_speed,
        st.steps,
        st.restarts,
        s.events,
        st.rhs_evals,
    )
}
