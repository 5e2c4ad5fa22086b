"""Reference timings from Stable-Baselines3, sb3-contrib and imitation on the tasks of
`cargo bench -p glidepath-learner --bench end_to_end`, with the same hyper-parameters
(rl-baselines3-zoo's) and budgets. Prints one JSON object.

    python sb3_reference.py --algo ppo --steps 100000 --threads 1

--threads 0 keeps torch's default thread count. Needs: stable-baselines3, sb3-contrib,
imitation (pip, outside the project's build).
"""
import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO, TD3, DDPG
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecNormalize


class ThresholdClock(BaseCallback):
    """Evaluates deterministically every `every` steps (10 episodes, as Glidepath's verify
    does), excluding evaluation time from the training clock, and records the first
    training time and step at which the mean return met `threshold`."""

    def __init__(self, eval_env, every, threshold, recurrent=False):
        super().__init__()
        self.eval_env, self.every, self.threshold, self.recurrent = eval_env, every, threshold, recurrent
        self.next = every
        self.paused = 0.0
        self.start = None
        self.hit = None

    def _on_training_start(self):
        self.start = time.perf_counter()

    def _on_step(self):
        if self.num_timesteps >= self.next:
            self.next = self.num_timesteps + self.every
            t = time.perf_counter() - self.start - self.paused
            p0 = time.perf_counter()
            if self.recurrent:
                self.eval_env.obs_rms = self.model.env.obs_rms
            mean, _ = evaluate_policy(self.model, self.eval_env, n_eval_episodes=10, deterministic=True)
            self.paused += time.perf_counter() - p0
            if self.hit is None and mean >= self.threshold:
                self.hit = (self.num_timesteps, t)
        return True

    def train_s(self):
        return time.perf_counter() - self.start - self.paused


def lin(v):
    return lambda progress: progress * v


class NoVelocity(gym.ObservationWrapper):
    """CartPole-v1 observing only cart position and pole angle (sb3-contrib's CartPoleNoVel)."""

    def __init__(self, env):
        super().__init__(env)
        high = env.observation_space.high[[0, 2]]
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)

    def observation(self, obs):
        return obs[[0, 2]]


def ppo_cartpole(seed, env=None):
    env = env or make_vec_env("CartPole-v1", n_envs=8, seed=seed)
    return PPO("MlpPolicy", env, n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20,
               ent_coef=0.0, learning_rate=lin(1e-3), clip_range=lin(0.2), seed=seed, device="cpu")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--algo", required=True, choices=["ppo", "td3", "ddpg", "rppo", "airl", "gail"])
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--expert-steps", type=int, default=100_000, help="PPO expert budget for airl/gail")
    a = ap.parse_args()
    if a.threads > 0:
        torch.set_num_threads(a.threads)
    eval_env = None
    if a.algo == "ppo":
        model = ppo_cartpole(a.seed)
        eval_env = gym.make("CartPole-v1")
    elif a.algo in ("td3", "ddpg"):
        env = gym.make("Pendulum-v1")
        cls = TD3 if a.algo == "td3" else DDPG
        model = cls("MlpPolicy", env, gamma=0.98, buffer_size=200_000, learning_starts=10_000,
                    action_noise=NormalActionNoise(np.zeros(1), 0.1 * np.ones(1)), learning_rate=1e-3,
                    policy_kwargs=dict(net_arch=[400, 300]), seed=a.seed, device="cpu")
        eval_env = gym.make("Pendulum-v1")
    elif a.algo == "rppo":
        from sb3_contrib import RecurrentPPO
        # rl-zoo's `normalize: true`: VecNormalize of observations and rewards, with the algorithm's γ.
        env = VecNormalize(make_vec_env("CartPole-v1", n_envs=8, seed=a.seed, wrapper_class=NoVelocity), gamma=0.98)
        model = RecurrentPPO("MlpLstmPolicy", env, n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98,
                             n_epochs=20, ent_coef=0.0, learning_rate=lin(1e-3), clip_range=lin(0.2),
                             policy_kwargs=dict(ortho_init=False, activation_fn=torch.nn.ReLU, lstm_hidden_size=64,
                                                enable_critic_lstm=True, net_arch=dict(pi=[64], vf=[64])),
                             seed=a.seed, device="cpu")
    else:
        from imitation.algorithms.adversarial.airl import AIRL
        from imitation.algorithms.adversarial.gail import GAIL
        from imitation.data import rollout
        from imitation.data.wrappers import RolloutInfoWrapper
        from imitation.rewards.reward_nets import BasicRewardNet, BasicShapedRewardNet
        from imitation.util.networks import RunningNorm
        rng = np.random.default_rng(a.seed)
        expert = ppo_cartpole(a.seed)
        expert.learn(a.expert_steps)
        venv = make_vec_env("CartPole-v1", n_envs=8, seed=a.seed, wrapper_class=RolloutInfoWrapper)
        demos = rollout.rollout(expert, venv, rollout.make_sample_until(min_episodes=10), rng=rng)
        learner = ppo_cartpole(a.seed, venv)
        if a.algo == "airl":
            net = BasicShapedRewardNet(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm)
            cls = AIRL
        else:
            net = BasicRewardNet(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm)
            cls = GAIL
        model = cls(demonstrations=demos, demo_batch_size=256, gen_replay_buffer_capacity=256, n_disc_updates_per_round=1,
                    venv=venv, gen_algo=learner, reward_net=net, allow_variable_horizon=True)
        eval_env = gym.make("CartPole-v1")
        t0 = time.perf_counter()
        model.train(a.steps)
        wall = time.perf_counter() - t0
        mean, _ = evaluate_policy(learner, eval_env, n_eval_episodes=10, deterministic=True)
        print(json.dumps({"algo": a.algo, "steps": a.steps, "threads": torch.get_num_threads(), "wall_s": wall,
                          "steps_per_s": a.steps / wall, "final_return": float(mean)}))
        return
    if a.algo == "rppo":
        eval_env = VecNormalize(make_vec_env("CartPole-v1", n_envs=1, seed=a.seed + 10_000, wrapper_class=NoVelocity), norm_reward=False, training=False)
        clock = ThresholdClock(eval_env, 10_000, 450.0, recurrent=True)
    elif a.algo == "ppo":
        clock = ThresholdClock(eval_env, 10_000, 475.0)
    else:
        clock = ThresholdClock(eval_env, 2_000, -200.0)
    model.learn(a.steps, callback=clock)
    wall = clock.train_s()
    if a.algo == "rppo":
        eval_env.obs_rms = model.env.obs_rms
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=10, deterministic=True)
    print(json.dumps({"algo": a.algo, "steps": a.steps, "threads": torch.get_num_threads(), "wall_s": wall,
                      "steps_per_s": a.steps / wall, "final_return": float(mean),
                      "threshold_step": clock.hit[0] if clock.hit else None,
                      "threshold_s": clock.hit[1] if clock.hit else None}))


if __name__ == "__main__":
    main()
