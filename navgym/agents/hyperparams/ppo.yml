# RL Zoo layout: one entry per env id. Used by `navgym train --algo ppo`.
EKFNavFast-v0:
  n_envs: 2
  n_timesteps: !!float 3e5
  policy: 'MultiInputPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_steps: 1024
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 10
  ent_coef: 0.005
  learning_rate: !!float 3e-4
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  env_wrapper:
    - navgym.agents.sb3.RLObservation:
        n_sectors: 36
EKFNav-v0:
  n_envs: 2
  n_timesteps: !!float 2e5
  policy: 'MultiInputPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_steps: 1024
  batch_size: 256
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 10
  ent_coef: 0.005
  learning_rate: !!float 3e-4
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]))"
  env_wrapper:
    - navgym.agents.sb3.RLObservation:
        n_sectors: 36
