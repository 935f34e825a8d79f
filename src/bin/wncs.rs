//! The `wncs` command line (DESIGN.md section 6).
//!
//! Exit codes: 0 ok, 2 bad input (the message names the file and field), 1 internal
//! error.

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wncs::model::{Model, ModelSettings};
use wncs::params::{load_plant, load_schedule, InputError, PlantDescription};
use wncs::report::model::ModelReport;

#[derive(Parser)]
#[command(name = "wncs", version, about = "Fault estimation for wireless networked control systems")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build the models of Chapter 3: discretisation, TDMA schedule, lifted, scheduler and
    /// integrated models.
    Model {
        /// Plant file (params/plants/*.yaml).
        #[arg(long, value_name = "FILE")]
        params: PathBuf,
        /// Schedule file (params/schedules/*.yaml); default: 1 ms slots, flat network, no
        /// delays or losses.
        #[arg(long, value_name = "FILE")]
        schedule: Option<PathBuf>,
        /// Print the whole model as JSON instead of a summary.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<InputError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Model { params, schedule, json } => model(&params, schedule.as_deref(), json),
    }
}

/// Loads the plant and schedule and builds every model; problems are [`InputError`]s.
fn build(params: &Path, schedule: Option<&Path>) -> Result<(PlantDescription, Model), InputError> {
    let description = load_plant(params)?;
    let plant = description.plant().map_err(|e| InputError::new(params, format!("plant.{}", e.field()), e))?;
    let names: Vec<String> = plant.subsystems().iter().map(|s| s.name.clone()).collect();
    let settings = match schedule {
        Some(path) => load_schedule(path, &names)?,
        None => ModelSettings::default(),
    };
    let model = Model::build(plant, &settings).map_err(|e| {
        let file = schedule.unwrap_or(params);
        let field = if schedule.is_some() { e.field() } else { format!("(default schedule) {}", e.field()) };
        InputError::new(file, field, e)
    })?;
    Ok((description, model))
}

fn model(params: &Path, schedule: Option<&Path>, json: bool) -> anyhow::Result<()> {
    let (description, model) = build(params, schedule)?;
    let three_tank = match &description {
        PlantDescription::ThreeTank(t) => Some(t),
        PlantDescription::CoupledLti(_) => None,
    };
    let report = ModelReport::new(description.kind(), &model, three_tank);
    if json {
        let text = serde_json::to_string_pretty(&report).context("serialising the model")?;
        println!("{text}");
    } else {
        print_summary(&report);
    }
    Ok(())
}

fn print_summary(r: &ModelReport) {
    let ms = |t: f64| t * 1e3;
    println!("plant: {} ({} sub-systems: {})", r.plant.kind, r.plant.subsystems.len(), r.plant.subsystems.join(", "));
    println!(
        "T_slot = {} ms, T_cyc,min = {} ms, T_period = {} ms (h = {}), theta = {} arithmetic units",
        ms(r.t_slot),
        ms(r.t_cyc_min),
        ms(r.t_period),
        r.h,
        r.theta
    );
    println!(
        "\n  {:<10}{:>9}{:>5}{:>5}{:>11}{:>7}   (3.3): slots = M + 1 + reserved",
        "sub-system", "T_cyc/ms", "l", "M", "reserved", "slots"
    );
    for s in &r.subsystems {
        println!("  {:<10}{:>9}{:>5}{:>5}{:>11}{:>7}", s.name, ms(s.t_cyc), s.l, s.sensors, s.reserved, s.slots);
    }
    println!("\n  {:<4}{:>12}  updated", "j", "offset/ms");
    for u in &r.units {
        println!("  {:<4}{:>12}  {}", u.j, ms(u.offset), u.subsystems_updated.join(", "));
    }
    let n = r.integrated.n_plant;
    println!(
        "\nlifted state n = {n}; scheduler n_s = {}; integrated n + n_s = {}",
        r.scheduler.n_s,
        n + r.scheduler.n_s
    );
    for (j, c) in r.integrated.c.iter().enumerate() {
        println!("  unit {j}: y_s has {} row(s)", c.len());
    }
    if let Some(s) = &r.scalars {
        println!("\nSection 6.1 scalars:");
        let v = serde_json::to_value(s).unwrap_or_default();
        if let Some(map) = v.as_object() {
            for (k, x) in map {
                println!("  {k:<8} = {:.6}", x.as_f64().unwrap_or(f64::NAN));
            }
        }
    }
    if let Some(l) = &r.linearisation {
        println!(
            "\nlinearised at the {} x = {:?} m; Taylor constant f(x, u) = {:?} m/s; equilibrium {:?} m",
            l.at.replace('_', " "),
            l.levels,
            l.affine,
            l.equilibrium
        );
    }
}
