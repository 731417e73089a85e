# The default recipe with a sharp (4 mm) anchor assignment and 2000 steps (about 15 minutes
# here). It met the held-out decoder bar before the default did; the default's 1 cm
# assignment is more precise on held-out pairs at 1800 steps (docs/results/README.md).
name: precise
device: flex
seed: 0
family:
  - ../embodiments/robotiq_2f85.yaml
  - ../embodiments/barrett.yaml
  - ../embodiments/allegro.yaml
  - ../embodiments/wuji.yaml
  - ../embodiments/robotiq_stick.yaml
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
  # Template points of the correspondence and kinematic step (the first 32 are also the
  # cross-attention's body tokens); 128 instead of 32 lowered the held-out contact error
  # 6-10% on the hands (kite eval-decoder, 2000 steps each).
  geometry_tokens: 128
  kinematic_step_iterations: 6
  # Every anchor also pulls its nearest body tokens in the kinematic step, so an intent
  # a few centimetres away from the body still moves it (the paper's "closest feasible
  # contact" behaviour, Sec. 4.4; without it keyboard Wuji -> Allegro Oracle was 0/10, with it 10/10).
  anchor_assignment_weight: 1.0
  # ... at a 4 mm scale, so that it picks the nearest body points rather than a blend.
  anchor_assignment_sigma_m: 0.004
  # psi's anchors are the contacts themselves (learnt pointers were 2-4 mm off them).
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
