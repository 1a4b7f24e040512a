# Stage 2 of the fast tactile segmenter (issues 22 and 20): fine-tuned from the shipped
# tactile_fast (diagrams/train_tactile_fast.yaml) at a lower learning rate on its three data sets
# and two more of forked cracks whose arms run alongside each other (s09's fork: the networks fill
# the ridge between the arms, which no crack of the other sets shows, their cracks kept 4 mm apart).
# All drawn with the widths train_tactile_fast.yaml was trained on:
# W="--crack-widths-mm 0.5 3 --width-distribution uniform"
# F="--branch-probability 1 --shallow-branch-share 1"
# .venv/bin/drake-crack make-dataset tactile $W --out data/tactile
# .venv/bin/drake-crack make-dataset tactile $W --sensor-variation --out data/tactile_varied
# .venv/bin/drake-crack make-photo-structures --images ../shared/data/crackforest/images \
#     --masks ../shared/data/crackforest/masks --out data/photo_specs --n 24 --seed 0
# .venv/bin/drake-crack make-dataset tactile --n 0 --structures data/photo_specs \
#     --sensor-variation --out data/tactile_photo_varied
# .venv/bin/drake-crack make-dataset tactile $W $F --out data/tactile_forks
# .venv/bin/drake-crack make-dataset tactile $W $F --sensor-variation \
#     --out data/tactile_forks_varied
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_fast_forks.yaml
kind: tactile
init_weights: models/weights/tactile_fast.safetensors
model:
  encoder: mobilenet_v2
  output_stride: 16
  decoder_channels: 64
  crack_class_weight: 1.0          # paper: plain cross-entropy (cracks are not rare here)
  input_scale: 0.5                 # 640x480 -> 320x240
  input: difference
sources:
  - name: tactile_varied
    data_dir: data/tactile_varied/train
    val_fraction: 0.15
    max_val_images: 60
  - name: tactile
    data_dir: data/tactile/train
    val_fraction: 0.15
    max_val_images: 60
  - name: tactile_photo_varied
    data_dir: data/tactile_photo_varied/train
    val_fraction: 0.15
    max_val_images: 60
  - name: tactile_forks
    data_dir: data/tactile_forks/train
    val_fraction: 0.15
    max_val_images: 60
  - name: tactile_forks_varied
    data_dir: data/tactile_forks_varied/train
    val_fraction: 0.15
    max_val_images: 60
crop:
  size_px: 224
  crack_centred_probability: 0.5
batch_size: 8
steps: 1200
learning_rate: 0.0005
warmup_steps: 50
val_every: 200
seed: 2
precision: auto
out_dir: runs/train_tactile_fast_forks
