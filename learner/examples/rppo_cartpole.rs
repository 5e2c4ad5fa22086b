use glidepath_actor::env::{CartPole, Env, VecEnv};
use glidepath_learner::eval::evaluate;
use glidepath_learner::recurrent_ppo::{RecurrentPpo, RecurrentPpoConfig};

fn main() {
    let seed: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(0);
    let cfg = RecurrentPpoConfig::cartpole_no_velocity();
    let mut env = VecEnv::new((0..cfg.ppo.n_envs).map(|_| CartPole::velocity_masked()).collect()).unwrap();
    let probe = CartPole::velocity_masked();
    let mut algo = RecurrentPpo::new(cfg, probe.observation_space(), probe.action_space(), seed).unwrap();
    let t0 = std::time::Instant::now();
    algo.learn(&mut env, 100_000, seed, |_, s| {
        if s.update % 40 == 0 {
            eprintln!("{} ts {} ret {:?} kl {:.4} ent {:.3} ev {:.3} ({:.0}s)", s.update, s.timesteps, s.episode_return, s.approx_kl, s.entropy, s.explained_variance, t0.elapsed().as_secs_f64());
        }
    })
    .unwrap();
    let el = t0.elapsed().as_secs_f64();
    let policy = algo.policy().unwrap();
    let mut st = policy.initial_state();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let mut e = CartPole::velocity_masked();
    let r = evaluate(&mut e, 10, 1000, |o, first| policy.act(o, &mut st, first, true, &mut rng).unwrap()).unwrap();
    println!("seed {seed} eval {:.1} ± {:.1} in {el:.1}s ({:.0} steps/s)", r.mean, r.std, 100_000.0 / el);
}
