# iDP3's published settings (YanjieZe/Improved-3D-Diffusion-Policy,
# config/idp3.yaml; see shared/reference/policy-facts.md), with our 256-point
# object-only clouds (paper appendix B.1) in place of iDP3's 4096 points.
# For GPUs: `device: cuda` needs a build with `--features cuda`.
name: paper
description: iDP3 (multi-stage PointNet, UNet [256, 512, 1024], DDIM 50/10, batch 64, lr 1e-4, 301 epochs)
device: cuda
seed: 0
num_points: 256
n_obs_steps: 2
horizon: 16
n_action_steps: 15
encoder:
  hidden: 128          # MultiStagePointNetEncoder h_dim
  stages: 4            # num_layers
  out_dim: 128         # pointcloud_encoder_cfg.out_channels
  layernorm: true      # use_layernorm
  state_mlp: [64, 64]  # DP3 state_mlp_size
unet:
  down_dims: [256, 512, 1024]
  kernel_size: 5
  n_groups: 8
  diffusion_step_embed_dim: 128
diffusion:
  num_train_timesteps: 50
  num_inference_steps: 10
  beta_schedule: squaredcos_cap_v2
  prediction_type: sample
  clip_sample: true
train:
  batch_size: 64
  epochs: 301
  lr: 1.0e-4
  betas: [0.95, 0.999]
  eps: 1.0e-8          # torch AdamW default
  weight_decay: 1.0e-6
  warmup_steps: 500
  ema: {power: 0.75, max_value: 0.9999}
  checkpoint_every: 5000
  log_every: 50
augment:
  # Simulation: off. The paper's real-world setting (appendix C.4): 0.003 / 0.01 / 0.1.
  point_noise_std_m: 0.0
  outlier_fraction: 0.0
  outlier_std_m: 0.0
