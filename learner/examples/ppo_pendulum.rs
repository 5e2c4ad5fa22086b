use glidepath_actor::env::{Env, Pendulum, VecEnv};
use glidepath_learner::adversarial::{AdversarialConfig, Adversary};
use glidepath_learner::eval::evaluate;
use glidepath_learner::ppo::Ppo;

fn main() {
    let steps: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(200_000);
    let cfg = AdversarialConfig::pendulum(Adversary::Gail).generator;
    let mut env = VecEnv::new((0..cfg.n_envs).map(|_| Pendulum::new()).collect()).unwrap();
    let probe = Pendulum::new();
    let mut ppo = Ppo::new(cfg, probe.observation_space(), probe.action_space(), 0).unwrap();
    let t0 = std::time::Instant::now();
    ppo.learn(&mut env, steps, 0, |p, s| {
        if s.update % 5 == 0 {
            let pol = p.policy().unwrap();
            let mut st = pol.initial_state();
            let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
            let r = evaluate(&mut Pendulum::new(), 5, 900, |o, _| pol.act(o, &mut st, false, true, &mut rng).unwrap()).unwrap();
            eprintln!("{} ts {} ret {:?} eval {:.1} ({:.0}s)", s.update, s.timesteps, s.episode_return, r.mean, t0.elapsed().as_secs_f64());
        }
    }).unwrap();
}
