use glidepath_actor::env::{CartPole, Env, VecEnv};
use glidepath_learner::eval::evaluate;
use glidepath_learner::ppo::{Ppo, PpoConfig};

fn main() {
    let seed: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(0);
    let cfg = PpoConfig::cartpole();
    let mut env = VecEnv::new((0..cfg.n_envs).map(|_| CartPole::new()).collect()).unwrap();
    let probe = CartPole::new();
    let mut ppo = Ppo::new(cfg, probe.observation_space(), probe.action_space(), seed).unwrap();
    let t0 = std::time::Instant::now();
    ppo.learn(&mut env, 100_000, seed, |_, s| {
        if s.update % 40 == 0 {
            eprintln!("{} ts {} ret {:?} kl {:.4} ent {:.3} ev {:.3}", s.update, s.timesteps, s.episode_return, s.approx_kl, s.entropy, s.explained_variance);
        }
    })
    .unwrap();
    let el = t0.elapsed().as_secs_f64();
    let policy = ppo.policy().unwrap();
    let mut st = policy.initial_state();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let mut e = CartPole::new();
    let r = evaluate(&mut e, 10, 1000, |o, _| policy.act(o, &mut st, false, true, &mut rng).unwrap()).unwrap();
    println!("seed {seed} eval {:.1} ± {:.1} in {el:.1}s ({:.0} steps/s)", r.mean, r.std, 100_000.0 / el);
}
