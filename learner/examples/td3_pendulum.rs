use glidepath_actor::env::{Env, Pendulum, VecEnv};
use glidepath_learner::eval::evaluate;
use glidepath_learner::td3::{Td3, Td3Config};

fn main() {
    let seed: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(0);
    let ddpg = std::env::args().nth(2).is_some_and(|s| s == "ddpg");
    let steps: u64 = std::env::args().nth(3).map(|s| s.parse().unwrap()).unwrap_or(20_000);
    let cfg = if ddpg { Td3Config::ddpg_pendulum() } else { Td3Config::pendulum() };
    let mut env = VecEnv::new(vec![Pendulum::new()]).unwrap();
    let probe = Pendulum::new();
    let mut algo = Td3::new(cfg, probe.observation_space(), probe.action_space(), seed).unwrap();
    let t0 = std::time::Instant::now();
    algo.learn(&mut env, steps, seed, |a, s| {
        if a.timesteps % 2000 == 0 {
            eprintln!("ts {} ret {:?} q {:.2} cl {:.3} ({:.1}s)", s.timesteps, s.episode_returns, s.mean_q, s.critic_loss, t0.elapsed().as_secs_f64());
        }
    })
    .unwrap();
    let el = t0.elapsed().as_secs_f64();
    let policy = algo.policy().unwrap();
    let mut st = policy.initial_state();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let mut e = Pendulum::new();
    let r = evaluate(&mut e, 10, 1000, |o, _| policy.act(o, &mut st, false, true, &mut rng).unwrap()).unwrap();
    println!("seed {seed} eval {:.1} ± {:.1} in {el:.1}s ({:.0} steps/s)", r.mean, r.std, steps as f64 / el);
}
