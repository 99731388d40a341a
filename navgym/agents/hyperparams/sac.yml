# RL Zoo layout: one entry per env id. Used by `navgym train --algo sac`.
EKFNavFast-v0:
  n_envs: 1
  n_timesteps: !!float 2e5
  policy: 'MultiInputPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 3e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  policy_kwargs: "dict(net_arch=[256, 256])"
  env_wrapper:
    - navgym.agents.sb3.RLObservation:
        n_sectors: 36
