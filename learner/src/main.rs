//! `glidepath-learner`: the learner's command line.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use glidepath_learner::verify::{VerifyOptions, run};

#[derive(Parser)]
#[command(version, about = "Glidepath learner")]
struct Cli {
    /// Threads for network computation (burn's CPU backend).
    #[arg(long, default_value_t = 2, global = true)]
    threads: usize,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train every algorithm on reference tasks with published results, over several
    /// seeds, and write a report (README.md table, results.json, PNG plots).
    Verify {
        #[arg(long, default_value = "verify-report")]
        out: PathBuf,
        #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
        seeds: Vec<u64>,
        /// Run only gates whose names start with these (e.g. ppo_cartpole,td3).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
    },
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    anyhow::ensure!(cli.threads >= 1, "--threads must be at least 1");
    glidepath_learner::set_threads(cli.threads).context("setting the compute thread count")?;
    match cli.command {
        Command::Verify { out, seeds, only } => {
            anyhow::ensure!(!seeds.is_empty(), "--seeds needs at least one seed");
            let report = run(&VerifyOptions { out: out.clone(), seeds, only }, |line| eprintln!("{line}")).map_err(|e| anyhow::anyhow!("{e}"))?;
            let failed: Vec<&str> = report.gates.iter().filter(|g| g.passed == Some(false)).map(|g| g.name.as_str()).collect();
            println!("report written to {}", out.display());
            anyhow::ensure!(failed.is_empty(), "gates failed: {}", failed.join(", "));
        }
    }
    Ok(())
}
