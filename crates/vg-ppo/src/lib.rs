//! PPO: the learner and the VecEnv trait it trains against.
