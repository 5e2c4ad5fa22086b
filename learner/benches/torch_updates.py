"""The peer of `cargo bench -p glidepath-learner --bench updates`: the same gradient steps
in PyTorch through Stable-Baselines3's own policy classes (the inner loops of SB3's
PPO.train and TD3.train, without their buffer bookkeeping). Prints one JSON object of
samples per second (median of 5 rounds).

    python torch_updates.py --threads 1
"""
import argparse
import json
import time

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3 import PPO, TD3
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


def median(xs):
    return sorted(xs)[len(xs) // 2]


def ppo_steps_per_s(policy, obs_dim, n_actions, batch, steps):
    """Samples/s of SB3's PPO gradient step on `policy`, one minibatch of `batch`."""
    obs = torch.rand(batch, obs_dim) * 0.4 - 0.2
    actions = torch.randint(0, n_actions, (batch,))
    old_log_prob = torch.full((batch,), -np.log(float(n_actions)))
    advantages = torch.randn(batch)
    returns = torch.rand(batch) * 10

    def step():
        values, log_prob, entropy = policy.evaluate_actions(obs, actions)
        adv = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        ratio = torch.exp(log_prob - old_log_prob)
        policy_loss = -torch.min(adv * ratio, adv * torch.clamp(ratio, 0.8, 1.2)).mean()
        value_loss = F.mse_loss(returns, values.flatten())
        loss = policy_loss + 0.0 * -torch.mean(entropy) + 0.5 * value_loss
        with torch.no_grad():
            log_ratio = log_prob - old_log_prob
            float(torch.mean((torch.exp(log_ratio) - 1) - log_ratio))
        policy.optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
        policy.optimizer.step()

    step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return steps * batch / (time.perf_counter() - t0)


def ppo_samples_per_s(batch, steps):
    model = PPO("MlpPolicy", gym.make("CartPole-v1"), device="cpu", seed=0)
    return ppo_steps_per_s(model.policy, 4, 2, batch, steps)


class PictureThenVector(BaseFeaturesExtractor):
    """Glidepath's multi-input encoder in torch: the first 64 x 64 values through the small
    Nature CNN (8 8x8/4, 16 4x4/2, 16 3x3/1, ReLU; 128 features, ReLU), the rest as they are."""

    def __init__(self, observation_space):
        super().__init__(observation_space, features_dim=128 + observation_space.shape[0] - 64 * 64)
        self.cnn = torch.nn.Sequential(
            torch.nn.Conv2d(1, 8, 8, stride=4), torch.nn.ReLU(),
            torch.nn.Conv2d(8, 16, 4, stride=2), torch.nn.ReLU(),
            torch.nn.Conv2d(16, 16, 3, stride=1), torch.nn.ReLU(),
            torch.nn.Flatten(), torch.nn.Linear(16 * 4 * 4, 128), torch.nn.ReLU())

    def forward(self, obs):
        picture = obs[:, :64 * 64].reshape(-1, 1, 64, 64)
        return torch.cat([self.cnn(picture), obs[:, 64 * 64:]], dim=1)


class PictureEnv(gym.Env):
    """Only its spaces are used: a 64 x 64 picture and 21 values, nine actions."""

    observation_space = gym.spaces.Box(0.0, 1.0, (64 * 64 + 21,), np.float32)
    action_space = gym.spaces.Discrete(9)


def ppo_image_samples_per_s(steps):
    model = PPO("MlpPolicy", PictureEnv(), device="cpu", seed=0, policy_kwargs=dict(features_extractor_class=PictureThenVector))
    return ppo_steps_per_s(model.policy, 64 * 64 + 21, 9, 64, steps)


def td3_samples_per_s(steps):
    model = TD3("MlpPolicy", gym.make("Pendulum-v1"), policy_kwargs=dict(net_arch=[400, 300]), device="cpu", seed=0)
    p = model.policy
    b = 256
    obs, next_obs = torch.rand(b, 3) * 2 - 1, torch.rand(b, 3) * 2 - 1
    actions, rewards, dones = torch.rand(b, 1) * 2 - 1, -torch.rand(b, 1), torch.zeros(b, 1)

    def step(i):
        with torch.no_grad():
            noise = (torch.randn_like(actions) * 0.2).clamp(-0.5, 0.5)
            next_a = (p.actor_target(next_obs) + noise).clamp(-1, 1)
            q_next = torch.cat(p.critic_target(next_obs, next_a), dim=1)
            q_next, _ = torch.min(q_next, dim=1, keepdim=True)
            target = rewards + (1 - dones) * 0.98 * q_next
        qs = p.critic(obs, actions)
        critic_loss = sum(F.mse_loss(q, target) for q in qs)
        p.critic.optimizer.zero_grad()
        critic_loss.backward()
        p.critic.optimizer.step()
        if i % 2 == 0:
            actor_loss = -p.critic.q1_forward(obs, p.actor(obs)).mean()
            p.actor.optimizer.zero_grad()
            actor_loss.backward()
            p.actor.optimizer.step()
            with torch.no_grad():
                for tp, sp in zip(p.critic_target.parameters(), p.critic.parameters()):
                    tp.mul_(0.995).add_(sp, alpha=0.005)
                for tp, sp in zip(p.actor_target.parameters(), p.actor.parameters()):
                    tp.mul_(0.995).add_(sp, alpha=0.005)

    for i in range(5):
        step(i)
    t0 = time.perf_counter()
    for i in range(steps):
        step(i)
    return steps * b / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    if a.threads > 0:
        torch.set_num_threads(a.threads)
    r = {"threads": torch.get_num_threads(), "ppo64": [], "ppo256": [], "ppo_image64": [], "td3": []}
    for _ in range(5):
        r["ppo64"].append(ppo_samples_per_s(64, 200))
        r["ppo256"].append(ppo_samples_per_s(256, 100))
        r["ppo_image64"].append(ppo_image_samples_per_s(20))
        r["td3"].append(td3_samples_per_s(40))
    print(json.dumps({k: (median(v) if isinstance(v, list) else v) for k, v in r.items()}))


if __name__ == "__main__":
    main()
