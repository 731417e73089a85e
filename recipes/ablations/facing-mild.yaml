# Ablation: the default recipe with a cost for facing the wrong way in the
# per-anchor assignment (model.anchor_assignment_facing_logit: 4; issue 21,
# item 5). A decoding setting: it trains the same weights as the default recipe.
# Measured in docs/results/ladder.md.
# The CPU-sized default recipe: the five simulation bodies of the paper
# (Robotiq, Barrett, Allegro, Wuji, Robotiq+Stick) trained jointly on this
# 2-core machine within about 15 minutes. Pairs are synthesized on the fly
# (fresh at every step). Smaller than the paper's model and batch; see
# recipes/paper.yaml for the paper's settings (appendix A.1.2).
name: facing-mild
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
  # Template points of the correspondence and kinematic step (the first 32 are also the
  # cross-attention's body tokens); 128 instead of 32 lowered the held-out contact error
  # 6-10% on the hands (kite eval-decoder, 2000 steps each; docs/results/README.md).
  geometry_tokens: 128
  kinematic_step_iterations: 6
  # Every anchor also pulls its nearest body tokens in the kinematic step, so an intent
  # a few centimetres away from the body still moves it (the paper's "closest feasible
  # contact" behaviour, Sec. 4.4; without it keyboard Wuji -> Allegro Oracle was 0/10, with it 10/10).
  anchor_assignment_weight: 1.0
  # ... over the body tokens within about a centimetre (4 mm in recipes/precise.yaml was
  # less precise on held-out pairs: docs/results/README.md).
  anchor_assignment_sigma_m: 0.01
  # A body token facing away from a contact loses up to 4 logits in that assignment.
  anchor_assignment_facing_logit: 4
  # psi's anchors are the contacts themselves (learnt pointers were 2-4 mm off them).
  anchors: sorted_contacts
train:
  # 1800 steps: 709-828 s here, each beside another training (2000 would leave less margin).
  steps: 1800
  batch_per_body: 64
  lr: 1.0e-3
  weight_decay: 1.0e-6
  warmup_steps: 200
  final_lr_fraction: 0.05
  data: on_the_fly
  checkpoint_every: 250
eval:
  examples_per_body: 1000
