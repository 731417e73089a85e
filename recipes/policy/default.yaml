# The CPU-sized default policy recipe: iDP3's structure and schedule
# (multi-stage PointNet, FiLM UNet1D, DDIM 50/10 with sample prediction, EMA
# 0.75/0.9999, horizon 16 / 2 observations / 15 executed), at smaller widths
# and a shorter, faster schedule; recipes/policy/paper.yaml has iDP3's values.
#
# Sizing (measured on this 2-core machine, shared with other builds): 4.5
# training steps/s in a release build (`kite bench policy`, target_dim 96), so
# the 6000 steps take ~23 minutes (`kite retarget-policy` on 800 cube
# demonstrations: 1372 s beside other jobs). 1500 steps (~5.5 minutes) left pi
# undertrained: Full keyboard Wuji -> Barrett / Allegro / Robotiq+Stick 76 / 84 /
# 86% at 1500 steps, 98 / 96 / 100% at 6000 (docs/results/ladder.md).
# Already at hidden 64, down_dims [64, 128, 256] and
# batch 64 (5.1 M parameters, still well below iDP3's widths) it ran at ~0.7
# steps/s, i.e. ~400 steps in 10 minutes, too few to learn. The PointNet
# over 2 x 256 points per example dominates the cost, so hidden 32 and batch 32;
# lr 5e-4 with 100 warm-up steps (iDP3: 1e-4 / 500) for the short schedule
# (iDP3: 301 epochs, ~47k steps at 10^4 windows). `kite bench policy` measures it.
name: default
device: flex
seed: 0
num_points: 256
n_obs_steps: 2
horizon: 16
n_action_steps: 15
encoder:
  hidden: 32          # iDP3: 128
  stages: 4
  out_dim: 64         # iDP3: 128
  layernorm: true
  state_mlp: [64, 64]
unet:
  down_dims: [32, 64, 128]   # iDP3: [256, 512, 1024]
  kernel_size: 5
  n_groups: 8
  diffusion_step_embed_dim: 64   # iDP3: 128
diffusion:
  num_train_timesteps: 50
  num_inference_steps: 10
  beta_schedule: squaredcos_cap_v2
  prediction_type: sample
  clip_sample: true
train:
  batch_size: 32      # iDP3: 64
  steps: 6000         # ~23 min release
  lr: 5.0e-4
  betas: [0.95, 0.999]
  eps: 1.0e-8
  weight_decay: 1.0e-6
  warmup_steps: 100
  ema: {power: 0.75, max_value: 0.9999}
  checkpoint_every: 500
  log_every: 10
augment:   # appendix C.4 noise, off in simulation (real robot: 0.003 / 0.01 / 0.1)
  point_noise_std_m: 0.0
  outlier_fraction: 0.0
  outlier_std_m: 0.0
