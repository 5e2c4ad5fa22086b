//! `coordinator eval --checkpoint … --episodes 300`: a glide run's evaluation
//! (`glidepath_coordinator::glide_eval`), an F-16 run's (`glidepath_coordinator::f16_eval`)
//! a transport-pitch run's (`glidepath_coordinator::pitch_eval`) or a ship-deck run's
//! (`glidepath_coordinator::ship_deck_eval`).

use anyhow::Result;
use glidepath_coordinator::config::EnvSpec;
use glidepath_coordinator::glide_eval::{EvalArgs, eval as glide, locate};
use glidepath_coordinator::f16_eval::eval as f16;
use glidepath_coordinator::pitch_eval::eval as pitch;
use glidepath_coordinator::ship_deck_eval::eval as ship_deck;

pub fn eval(args: EvalArgs, compare: &[std::path::PathBuf]) -> Result<()> {
    let (_, config) = locate(&args.checkpoint, args.config.as_deref())?;
    if let EnvSpec::TransportPitch { .. } = config.env {
        let evaluation = pitch(&args, compare)?;
        println!("{}", evaluation.table());
        for path in &evaluation.written {
            println!("wrote {}", path.display());
        }
        return Ok(());
    }
    if let EnvSpec::ShipDeck { .. } = config.env {
        let evaluation = ship_deck(&args)?;
        println!("{}", evaluation.table());
        for path in &evaluation.written {
            println!("wrote {}", path.display());
        }
        return Ok(());
    }
    if let EnvSpec::F16HeadingAltitude { .. } = config.env {
        let evaluation = f16(&args)?;
        println!("{}", evaluation.table());
        println!("wrote {}: f16.mcap and each scenario's time histories (PNG)", args.out.display());
        return Ok(());
    }
    let evaluation = glide(&args)?;
    println!("{}", evaluation.table());
    println!("wrote {}: agent.mcap, baseline.mcap, top_view.png, altitude.png, success_vs_distance.png", args.out.display());
    Ok(())
}
