# Ablation (2026-12-17): the default recipe with sorted-contact anchors (psi's anchors are
# the contacts themselves) and the default's 32 geometry tokens. Measured in
# docs/results/README.md: a lower held-out decoder error than the default and an equal
# or higher Oracle-Intent success on the cells run, yet still above the bar on Allegro
# and Wuji.
name: sorted32
device: flex
seed: 0
family:
  - ../../embodiments/robotiq_2f85.yaml
  - ../../embodiments/barrett.yaml
  - ../../embodiments/allegro.yaml
  - ../../embodiments/wuji.yaml
  - ../../embodiments/robotiq_stick.yaml
model:
  d_model: 64
  heads: 4
  d_ff: 256
  encoder_layers: 2
  decoder_layers: 1
  z_dim: 96
  queries: 4
  fourier_octaves: 6
  readout_tokens: 4
  anchors_per_query: 2
  token_hidden: 16
  correspondence_sigma_m: 0.02
  geometry_tokens: 32
  kinematic_step_iterations: 6
  # Every anchor also pulls its nearest body tokens in the kinematic step, so an intent
  # a few centimetres away from the body still moves it (the paper's "closest feasible
  # contact" behaviour, Sec. 4.4; without it keyboard Wuji -> Allegro Oracle was 0/10, with it 10/10).
  anchor_assignment_weight: 0.3
  anchors: sorted_contacts
train:
  steps: 2000
  batch_per_body: 64
  lr: 1.0e-3
  weight_decay: 1.0e-6
  warmup_steps: 200
  final_lr_fraction: 0.05
  data: on_the_fly
  checkpoint_every: 250
eval:
  examples_per_body: 1000
