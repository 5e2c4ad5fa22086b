//! PPO, recurrent PPO, TD3/DDPG, AIRL and GAIL.
//!
//! Empty until the learning-core issue (issue 3); nothing here is used yet.
