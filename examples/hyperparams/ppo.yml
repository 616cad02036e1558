# RL Baselines3 Zoo hyperparameters for PPO on softtwin/GripperControl-v0 (the settings of
# examples/ppo_gripper_control.py). Run from the repository root:
#
#   python -m rl_zoo3.train --algo ppo --env softtwin/GripperControl-v0 \
#       --gym-packages softtwin -conf examples/hyperparams/ppo.yml
#
# The zoo steps a DummyVecEnv of single environments; every training gripper ages across its
# episodes (the environment's default), where the example starts each episode with a fresh one.
softtwin/GripperControl-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: "MlpPolicy"
  # observations and rewards scaled by running statistics (SB3's VecNormalize)
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  # per motor: stop, full speed forward or full speed back
  env_wrapper:
    - softtwin.envs.wrappers.FullSpeedActions
  # commands below a tenth of max_speed stop the motor
  env_kwargs:
    action_deadband: 0.1
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 1e-3
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=[64, 64])"
