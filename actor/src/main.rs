//! `glidepath-actor`: the actor process. Until the training service lands, its one
//! subcommand is the environment demo.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use glidepath_actor::demo::{run_demo, DemoArgs};

#[derive(Parser)]
#[command(name = "glidepath-actor", version, about = "Glidepath actor: simulators and guidance environments")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Fly N episodes of the classical baseline guidance and print paper 004's metrics table.
    #[command(allow_negative_numbers = true)]
    Demo {
        #[arg(long, value_enum, default_value = "default")]
        variant: glidepath_actor::env::GlideVariant,
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Steady wind speed, ft/min (paper 004's unit); drawn uniformly in [0, this].
        #[arg(long, default_value_t = 0.0)]
        wind_fpm: f64,
        /// Target spawn radius, km (paper 004 Table 3: 0.5 to 2).
        #[arg(long, default_value_t = 2.0)]
        spawn_radius_km: f64,
        /// Dryden turbulence, wind at 20 ft in knots (0: off).
        #[arg(long, default_value_t = 0.0)]
        turbulence_kt: f64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Physics rate, Hz.
        #[arg(long, default_value_t = 120.0)]
        physics_hz: f64,
        /// Write every episode to this MCAP file.
        #[arg(long)]
        mcap: Option<PathBuf>,
    },
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Demo { variant, episodes, wind_fpm, spawn_radius_km, turbulence_kt, seed, physics_hz, mcap } => {
            let args = DemoArgs { variant, episodes, wind_fpm, spawn_radius_km, turbulence_kt, seed, physics_hz, mcap };
            let report = run_demo(&args).context("demo failed")?;
            print!("{report}");
        }
    }
    Ok(())
}
