# A tiny policy recipe for tests: trains in seconds. Not for real use.
name: tiny
device: flex
seed: 0
num_points: 32
n_obs_steps: 2
horizon: 8
n_action_steps: 4
encoder:
  hidden: 16
  stages: 2
  out_dim: 16
  layernorm: true
  state_mlp: [16]
unet:
  down_dims: [16, 32]
  kernel_size: 5
  n_groups: 8
  diffusion_step_embed_dim: 16
diffusion:
  num_train_timesteps: 50
  num_inference_steps: 10
  beta_schedule: squaredcos_cap_v2
  prediction_type: sample
  clip_sample: true
train:
  batch_size: 32
  steps: 300
  lr: 3.0e-3
  betas: [0.95, 0.999]
  eps: 1.0e-8
  weight_decay: 1.0e-6
  warmup_steps: 20
  ema: {power: 0.75, max_value: 0.9999}
  checkpoint_every: 100
  log_every: 10
