use std::time::Instant;
use glidepath_actor::env::{Env, Pendulum};
use glidepath_learner::nn::params::polyak;
use glidepath_learner::td3::{Td3, Td3Config};
use glidepath_replay::Transition;
use burn::module::Module;

fn main() {
    let probe = Pendulum::new();
    let mut algo = Td3::new(Td3Config::pendulum(), probe.observation_space(), probe.action_space(), 0).unwrap();
    for i in 0..1000 {
        let x = i as f32 * 0.001;
        algo.buffer.push(&Transition { obs: vec![x, 1.0 - x, 0.3], action: vec![x], reward: -x, next_obs: vec![x, 1.0, 0.2], terminated: false, discount: 0.98 }).unwrap();
    }
    for _ in 0..20 { algo.train_step().unwrap(); }
    let n = 100;
    let t = Instant::now();
    for _ in 0..n { algo.train_step().unwrap(); }
    println!("train_step {:.2} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
    let t = Instant::now();
    let mut tgt = algo.critic.valid();
    for _ in 0..n { tgt = polyak(tgt, &algo.critic.valid(), 0.005); }
    println!("critic polyak {:.2} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
    let t = Instant::now();
    for _ in 0..n { let _ = algo.actor.valid(); }
    println!("actor valid {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
    let t = Instant::now();
    for _ in 0..n { let _ = algo.policy_actions(&[0.1, 0.2, 0.3]); }
    println!("policy_actions {:.3} ms", t.elapsed().as_secs_f64() * 1e3 / n as f64);
}
