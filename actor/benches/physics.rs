//! Physics and environment throughput, single-threaded, beside JSBSim's own c172p and f16.
//!
//! `cargo bench -p glidepath-actor --bench physics` — prints the median of 5 interleaved
//! rounds for each case and the ratio of Glidepath's physics steps/s to JSBSim's
//! `fdm.run()` calls/s (both at 120 Hz: the C172P engine off, the F-16 trimmed level at
//! 30,000 ft with its FCS and engine running). JSBSim is timed by `jsbsim_c172p.py` and
//! `jsbsim_f16.py --steps` beside this file (needs `pip install jsbsim==1.3.3` for the
//! `python3` on the PATH); without it the JSBSim rows say so and the other rows still run.

use std::hint::black_box;
use std::process::Command;
use std::sync::Arc;
use std::time::Instant;

use glidepath_actor::env::{GlideConfig, GlideEnv, VecEnv};
use glidepath_actor::fdm::sim::state_in_wind;
use glidepath_actor::fdm::f16::{trim_level, F16};
use glidepath_actor::fdm::units::FT_TO_M;
use glidepath_actor::fdm::{trim_glide, Aircraft, Atmosphere, AutopilotConfig, Controls, SimConfig, Simulation, WindConfig};
use nalgebra::{UnitQuaternion, Vector3};

const ROUNDS: usize = 5;

fn physics_steps_per_s(steps: usize) -> f64 {
    let ac = Arc::new(Aircraft::c172p());
    let alt = 3000.0 * FT_TO_M;
    let trim = trim_glide(&ac, &Atmosphere::default(), alt, AutopilotConfig::default().target_ias_mps()).expect("trim");
    let att = UnitQuaternion::from_euler_angles(0.0, trim.pitch_rad(), 0.0);
    let start = state_in_wind(Vector3::new(0.0, 0.0, -alt), att, trim.air_velocity_body(), Vector3::zeros(), &WindConfig::calm());
    let mut sim = Simulation::new(ac.clone(), SimConfig::default(), WindConfig::calm(), start);
    let controls = Controls { elevator: trim.elevator_rad, ..Default::default() };
    sim.set_controls(controls);
    let t0 = Instant::now();
    for i in 0..steps {
        // A 3000 ft glide lasts ~30 k steps; restart well before the ground.
        if i % 20_000 == 0 {
            sim = Simulation::new(ac.clone(), SimConfig::default(), WindConfig::calm(), start);
            sim.set_controls(controls);
        }
        sim.step();
    }
    black_box(sim.state());
    steps as f64 / t0.elapsed().as_secs_f64()
}

fn f16_steps_per_s(steps: usize) -> f64 {
    let ac = Arc::new(F16::shipped());
    let trim = trim_level(&ac, &Atmosphere::default(), 30_000.0 * FT_TO_M, 750.0 * FT_TO_M).expect("trim");
    let mut sim = trim.simulation(ac, SimConfig::default(), WindConfig::calm(), 0.0);
    let t0 = Instant::now();
    for _ in 0..steps {
        sim.step();
    }
    black_box(sim.rigid_body());
    steps as f64 / t0.elapsed().as_secs_f64()
}

fn jsbsim_f16_steps_per_s(steps: usize) -> Result<f64, String> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/jsbsim_f16.py");
    let out = Command::new("python3").arg(script).arg("--steps").arg(steps.to_string()).output().map_err(|e| e.to_string())?;
    let text = String::from_utf8_lossy(&out.stdout);
    text.lines()
        .find_map(|l| l.strip_prefix("jsbsim_f16_steps_per_s ").and_then(|v| v.trim().parse::<f64>().ok()))
        .ok_or_else(|| format!("jsbsim script failed: {}", String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")))
}

fn env_steps_per_s(physics_hz: f64, num_envs: usize, agent_steps: usize) -> f64 {
    let cfg = GlideConfig { physics_hz, ..GlideConfig::default() };
    let envs = (0..num_envs).map(|_| GlideEnv::new(cfg.clone()).expect("env")).collect();
    let mut venv = VecEnv::new(envs).expect("vec env");
    venv.reset(Some(0)).expect("reset");
    let actions: Vec<f32> = (0..num_envs).map(|i| (i as f32 / num_envs as f32) * 2.0 - 1.0).collect();
    let t0 = Instant::now();
    let mut done = 0;
    while done < agent_steps {
        black_box(venv.step(&actions).expect("step"));
        done += num_envs;
    }
    done as f64 / t0.elapsed().as_secs_f64()
}

fn jsbsim_steps_per_s(steps: usize) -> Result<f64, String> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/jsbsim_c172p.py");
    let out = Command::new("python3").arg(script).arg(steps.to_string()).output().map_err(|e| e.to_string())?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().find(|l| l.starts_with("jsbsim_steps_per_s")).ok_or_else(|| {
        format!("jsbsim script failed: {}", String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or(""))
    })?;
    let mut it = line.split_whitespace();
    let rate = it.nth(1).and_then(|v| v.parse::<f64>().ok()).ok_or("unparseable rate")?;
    let thrust = it.nth(1).and_then(|v| v.parse::<f64>().ok()).ok_or("unparseable thrust")?;
    if thrust.abs() > 1e-3 {
        return Err(format!("JSBSim engine is not off: thrust {thrust} lbf"));
    }
    Ok(rate)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes --bench; nothing to parse.
    let mut physics = Vec::new();
    let mut jsbsim = Vec::new();
    let mut env60 = Vec::new();
    let mut env120 = Vec::new();
    let mut vec120 = Vec::new();
    let mut jsbsim_error = None;
    let mut f16 = Vec::new();
    let mut jsbsim_f16 = Vec::new();
    let mut jsbsim_f16_error = None;
    for _ in 0..ROUNDS {
        physics.push(physics_steps_per_s(1_000_000));
        match jsbsim_steps_per_s(200_000) {
            Ok(r) => jsbsim.push(r),
            Err(e) => jsbsim_error = Some(e),
        }
        f16.push(f16_steps_per_s(200_000));
        match jsbsim_f16_steps_per_s(100_000) {
            Ok(r) => jsbsim_f16.push(r),
            Err(e) => jsbsim_f16_error = Some(e),
        }
        env60.push(env_steps_per_s(60.0, 1, 20_000));
        env120.push(env_steps_per_s(120.0, 1, 20_000));
        vec120.push(env_steps_per_s(120.0, 16, 20_000));
    }
    let p = median(physics);
    println!("case                                         median/s   (of {ROUNDS} rounds, one thread)");
    println!("glidepath C172P physics steps (120 Hz)       {p:>12.0}");
    match (jsbsim.is_empty(), jsbsim_error) {
        (false, _) => {
            let j = median(jsbsim);
            println!("JSBSim 1.3.3 c172p fdm.run() (120 Hz, off)   {j:>12.0}");
            println!("ratio glidepath / JSBSim                     {:>12.1}", p / j);
        }
        (true, e) => println!("JSBSim c172p: not measured ({})", e.unwrap_or_default()),
    }
    let f = median(f16);
    println!("glidepath F-16 physics steps (120 Hz)        {f:>12.0}");
    match (jsbsim_f16.is_empty(), jsbsim_f16_error) {
        (false, _) => {
            let j = median(jsbsim_f16);
            println!("JSBSim 1.3.3 f16 fdm.run() (120 Hz)          {j:>12.0}");
            println!("ratio glidepath / JSBSim                     {:>12.1}", f / j);
        }
        (true, e) => println!("JSBSim f16: not measured ({})", e.unwrap_or_default()),
    }
    println!("glide env agent steps, 60 Hz (12 physics)    {:>12.0}", median(env60));
    println!("glide env agent steps, 120 Hz (24 physics)   {:>12.0}", median(env120));
    println!("VecEnv ×16 agent steps, 120 Hz               {:>12.0}", median(vec120));
}
