# RL Zoo layout. PPO as in ppo.yml plus a world curriculum: from turtlebot3_world only, the share of
# seeded random rooms (random-0 .. random-999, disjoint from the comparison's held-out random-9000+)
# grows to 50 % over the first 300 episodes of each env.
# `navgym train --algo ppo --hyperparams navgym/agents/hyperparams/ppo_curriculum.yml ...`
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
    - navgym.agents.rl_obs.WorldCurriculum:
        p_random_max: 0.5
        ramp_episodes: 300
        n_random_worlds: 1000
