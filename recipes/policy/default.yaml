# The CPU-sized default policy recipe (iDP3's structure, smaller widths).
name: default
device: flex
seed: 0
num_points: 256
n_obs_steps: 2
horizon: 16
n_action_steps: 15
encoder:
  hidden: 32
  stages: 4
  out_dim: 64
  layernorm: true
  state_mlp: [64, 64]
unet:
  down_dims: [32, 64, 128]
  kernel_size: 5
  n_groups: 8
  diffusion_step_embed_dim: 64
diffusion:
  num_train_timesteps: 50
  num_inference_steps: 10
  beta_schedule: squaredcos_cap_v2
  prediction_type: sample
  clip_sample: true
train:
  batch_size: 32
  steps: 1500
  lr: 5.0e-4
  betas: [0.95, 0.999]
  eps: 1.0e-8
  weight_decay: 1.0e-6
  warmup_steps: 100
  ema: {power: 0.75, max_value: 0.9999}
  checkpoint_every: 250
  log_every: 10
augment:
  point_noise_std_m: 0.0
  outlier_fraction: 0.0
  outlier_std_m: 0.0
