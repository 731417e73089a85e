# The paper's settings (appendix A.1.2): Adam lr 1e-4, weight decay 1e-6,
# per-body batch 512, cosine schedule with 2000 warm-up steps, 800 epochs over
# 10^6 pairs per body = 800 * 10^6 / 512 = 1 562 500 steps. The architecture
# follows appendix A.1.2 (set encoder with a read-out token; 4 intent queries
# cross-attending 32 body tokens); its widths are not stated in the paper and
# are chosen here. GPU work: build with `--features cuda`.
name: paper
device: cuda
seed: 0
family:
  - ../embodiments/robotiq_2f85.yaml
  - ../embodiments/barrett.yaml
  - ../embodiments/allegro.yaml
  - ../embodiments/wuji.yaml
  - ../embodiments/robotiq_stick.yaml
model:
  d_model: 128
  heads: 4
  d_ff: 512
  encoder_layers: 3
  decoder_layers: 2
  z_dim: 128
  queries: 4
  fourier_octaves: 6
  anchor_assignment_weight: 0.3
train:
  steps: 1562500
  batch_per_body: 512
  lr: 1.0e-4
  weight_decay: 1.0e-6
  warmup_steps: 2000
  final_lr_fraction: 0.0
  data: on_the_fly
  checkpoint_every: 10000
eval:
  examples_per_body: 10000
