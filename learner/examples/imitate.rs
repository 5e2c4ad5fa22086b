use glidepath_actor::env::{CartPole, Env, VecEnv, WithoutReward};
use glidepath_learner::adversarial::{AdversarialConfig, AdversarialTrainer, Adversary};
use glidepath_learner::demonstrations::Demonstrations;
use glidepath_learner::eval::evaluate;
use glidepath_learner::ppo::{Ppo, PpoConfig};

fn main() {
    let kind = std::env::args().nth(1).unwrap_or("gail".into());
    let steps: u64 = std::env::args().nth(2).map(|s| s.parse().unwrap()).unwrap_or(200_000);
    let seed = 0;
    let cfg = PpoConfig::cartpole();
    let mut env = VecEnv::new((0..cfg.n_envs).map(|_| CartPole::new()).collect()).unwrap();
    let probe = CartPole::new();
    let mut ppo = Ppo::new(cfg, probe.observation_space(), probe.action_space(), seed).unwrap();
    ppo.learn(&mut env, 100_000, seed, |_, _| {}).unwrap();
    let expert = ppo.policy().unwrap();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let mut st = expert.initial_state();
    let (demos, rets) = Demonstrations::record(&mut CartPole::new(), 10, 500, |o, _| expert.act(o, &mut st, false, true, &mut rng).unwrap()).unwrap();
    eprintln!("expert returns {rets:?}, {} transitions", demos.len());
    let adv = if kind == "gail" { Adversary::Gail } else { Adversary::Airl { state_only: kind == "airl-s" } };
    let acfg = AdversarialConfig::cartpole(adv);
    let mut env = VecEnv::new((0..acfg.generator.n_envs).map(|_| WithoutReward(CartPole::new())).collect()).unwrap();
    let mut tr = AdversarialTrainer::new(acfg, probe.observation_space(), probe.action_space(), demos, seed).unwrap();
    let t0 = std::time::Instant::now();
    tr.learn(&mut env, steps, seed, |t, s| {
        if s.round % 50 == 0 {
            let p = t.generator.policy().unwrap();
            let mut st = p.initial_state();
            let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
            let r = evaluate(&mut CartPole::new(), 5, 900, |o, _| p.act(o, &mut st, false, true, &mut rng).unwrap()).unwrap();
            eprintln!("round {} loss {:.3} accE {:.2} accG {:.2} rew {:.3} eval {:.1} ({:.0}s)", s.round, s.disc_loss, s.expert_accuracy, s.generator_accuracy, s.mean_learned_reward, r.mean, t0.elapsed().as_secs_f64());
        }
    }).unwrap();
}
