//! What the ship deck's camera picture costs: environment steps per second with the
//! `relative` observation (no picture) and with `image` (a 64 × 64 picture drawn every
//! step), the same starts and actions, and pictures per second of the renderer alone.
//!
//! `cargo bench -p glidepath-actor --bench ship_deck_camera` — medians of 5 interleaved
//! rounds, one thread; the ratio is image ÷ relative (the peer: the same environment
//! without the picture).

use std::hint::black_box;
use std::time::Instant;

use glidepath_actor::env::ship_deck::{ShipDeckConfig, ShipDeckEnv, ShipDeckObservation, ShipDeckRenderer, ShipDeckSettings, ShipDeckStart};
use glidepath_actor::env::Env;

const ROUNDS: usize = 5;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn config(observation: ShipDeckObservation) -> ShipDeckConfig {
    let renderer = (observation == ShipDeckObservation::Image).then_some(ShipDeckRenderer::Raster);
    ShipDeckConfig { observation, renderer, settings: ShipDeckSettings { sea_state_min: 4, sea_state_max: 4, vessel_speed_mps: 2.5, ..Default::default() }, ..ShipDeckConfig::default() }
}

/// Hovering 30 m astern of the pad and 10 m above it, looking at the ship: every picture
/// has the hull, the superstructure and the pad in it.
fn start() -> ShipDeckStart {
    ShipDeckStart { forward_m: -30.0, starboard_m: 0.0, height_m: 10.0, yaw_from_ship_deg: 0.0, speed_mps: 0.0 }
}

fn steps_per_s(observation: ShipDeckObservation, steps: usize) -> f64 {
    let mut env = ShipDeckEnv::new(config(observation)).expect("env");
    let t0 = Instant::now();
    let mut done = 0;
    let mut episode = 0;
    while done < steps {
        env.reset(Some(episode), Some(&start())).expect("reset");
        episode += 1;
        for _ in 0..100 {
            let s = env.step(&[8.0]).expect("step");
            black_box(&s.obs);
            done += 1;
            if s.terminated || s.truncated {
                break;
            }
        }
    }
    done as f64 / t0.elapsed().as_secs_f64()
}

fn pictures_per_s(pictures: usize) -> f64 {
    let mut env = ShipDeckEnv::new(config(ShipDeckObservation::Image)).expect("env");
    env.reset(Some(0), Some(&start())).expect("reset");
    let (uav, ship, t) = env.world().expect("running");
    let (state, pose) = (uav.state().clone(), ship.pose(t));
    let t0 = Instant::now();
    for _ in 0..pictures {
        black_box(env.camera_image(&pose, &state));
    }
    pictures as f64 / t0.elapsed().as_secs_f64()
}

fn main() {
    let (mut relative, mut image, mut pictures) = (vec![], vec![], vec![]);
    for _ in 0..ROUNDS {
        relative.push(steps_per_s(ShipDeckObservation::Relative, 20_000));
        image.push(steps_per_s(ShipDeckObservation::Image, 20_000));
        pictures.push(pictures_per_s(20_000));
    }
    let (r, i, p) = (median(relative), median(image), median(pictures));
    println!("case                                          median/s   (of {ROUNDS} rounds, one thread)");
    println!("ship deck env steps, relative (no picture)   {r:>12.0}");
    println!("ship deck env steps, image (64 × 64 drawn)   {i:>12.0}");
    println!("ratio image / relative                       {:>12.2}", i / r);
    println!("64 × 64 pictures drawn (renderer alone)      {p:>12.0}");
}
