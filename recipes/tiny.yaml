# A tiny recipe for tests: two small bodies, a few steps.
name: tiny
device: flex
seed: 0
family:
  - ../embodiments/robotiq_2f85.yaml
  - ../embodiments/barrett.yaml
model:
  d_model: 16
  heads: 2
  d_ff: 32
  encoder_layers: 1
  decoder_layers: 1
  z_dim: 32
  queries: 4
  anchors_per_query: 1
  kinematic_step_iterations: 2
  # Every anchor also pulls its nearest body tokens in the kinematic step, so an intent
  # a few centimetres away from the body still moves it (the paper's "closest feasible
  # contact" behaviour, Sec. 4.4; without it keyboard Wuji -> Allegro Oracle was 0/10, with it 10/10).
  anchor_assignment_weight: 0.3
train:
  steps: 12
  batch_per_body: 8
  lr: 1.0e-3
  weight_decay: 1.0e-6
  warmup_steps: 3
  final_lr_fraction: 0.1
  data: on_the_fly
  checkpoint_every: 5
eval:
  examples_per_body: 16
