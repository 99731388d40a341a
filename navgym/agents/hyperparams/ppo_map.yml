# RL Zoo layout. PPO with the map-seeing features extractor (navgym.agents.map_policy.MapFeaturesExtractor,
# added by build_map_ppo: a YAML string cannot name a class): a CNN over the SLAM wrapper's 64 x 64
# egocentric local map at 0.1 m (6.4 m square, about the LDS-01's 3.5 m range each way) plus an MLP over
# 36 scan sectors, the goal, the last command and the pose std. The image is not normalised by VecNormalize
# (SB3 scales it to [0, 1]); the vector keys are. A ScenarioCurriculum draws training-seed episodes of the
# suite (seeds 0-199 of each family, never the held-out 9000+): tb3 only at first, then up to 60 % clutter
# and office over the first 200 episodes of each env.
# `build_map_ppo("EKFNavFast-v0")` in navgym/agents/map_policy.py reads this file.
EKFNavFast-v0:
  n_envs: 2
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  n_steps: 1024
  batch_size: 512
  gae_lambda: 0.95
  gamma: 0.99
  n_epochs: 4
  ent_coef: 0.005
  learning_rate: !!float 3e-4
  clip_range: 0.2
  policy_kwargs: "dict(net_arch=dict(pi=[128, 128], vf=[128, 128]), features_extractor_kwargs=dict(channels=(16, 32, 32), map_features=128, vector_features=64))"
  env_kwargs:
    max_episode_steps: 2500  # the longest family budget (office); ScenarioCurriculum cuts each at its own
    local_map_size: 64
    local_map_resolution_m: 0.1
  env_wrapper:
    - navgym.agents.map_policy.MapObservation:
        n_sectors: 36
    - navgym.agents.map_policy.ScenarioCurriculum:
        families: ['tb3', 'office']
        base: 'tb3'
        p_mix_max: 0.6
        ramp_episodes: 200
        pool_seeds: 200
  curriculum_stages:  # read by `navgym train --algo ppo-map`: total env steps -> family weights
    - at_step: 0
      weights: {tb3: 1.0}
    - at_step: 30000
      weights: {tb3: 0.5, office: 0.5}
