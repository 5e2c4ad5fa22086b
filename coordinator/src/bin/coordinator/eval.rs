//! `coordinator eval --checkpoint … --episodes 300` (`glidepath_coordinator::glide_eval`).

use anyhow::Result;
use glidepath_coordinator::glide_eval::{EvalArgs, eval as run};

pub fn eval(args: EvalArgs) -> Result<()> {
    let evaluation = run(&args)?;
    println!("{}", evaluation.table());
    println!("wrote {}: agent.mcap, baseline.mcap, top_view.png, altitude.png, success_vs_distance.png", args.out.display());
    Ok(())
}
