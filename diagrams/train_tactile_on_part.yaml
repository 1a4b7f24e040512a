# A stage 4 of the fast tactile segmenter tried (issue 22) and NOT shipped: stage 3 (the
# default, diagrams/train_tactile_fast_long.yaml) trained on for 1200 steps with the pixels past
# the part's edge left out of the loss and the validation score (ignore_off_part: the data sets'
# parts/, tactile.dataset). Held out, on the part, it scored 0.946 / 0.923 against stage 3's
# 0.949 / 0.930 (plain / varied; BENCHMARKS.md, issue 22), so it replaced nothing.
# Why it was tried: a view hanging over the part's edge and a view of a crack whose other wall
# is out of view show the same thing, the gel hanging free beside one wall; the labels call the
# first no crack and the second crack, so the network was taught both answers for one picture
# (at stage 3, 38 % of the wrong pixels on the plain held-out set were marks past the part's
# edge). The inspection tells the two apart by the part's outline (tactile.reconstructor).
# The data sets are made as in train_tactile_fast_forks.yaml (run again, a finished set gets its
# parts/ from its meta); stage 3's weights are in git:
# git show 1ed8fd9:models/weights/tactile_default.safetensors > runs/tactile_stage3.safetensors
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_on_part.yaml
# The seed (3) is stage 3's, so the validation images are ones stage 3 never trained on (349 of
# them were stage 2's training images: stage 3's note); the held-out structures, which no stage
# saw, are the model's figures.
kind: tactile
init_weights: runs/tactile_stage3.safetensors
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
    ignore_off_part: true
  - name: tactile
    data_dir: data/tactile/train
    val_fraction: 0.15
    max_val_images: 60
    ignore_off_part: true
  - name: tactile_photo_varied
    data_dir: data/tactile_photo_varied/train
    val_fraction: 0.15
    max_val_images: 60
    ignore_off_part: true
  - name: tactile_forks
    data_dir: data/tactile_forks/train
    val_fraction: 0.15
    max_val_images: 60
    ignore_off_part: true
  - name: tactile_forks_varied
    data_dir: data/tactile_forks_varied/train
    val_fraction: 0.15
    max_val_images: 60
    ignore_off_part: true
crop:
  size_px: 224
  crack_centred_probability: 0.5
batch_size: 8
steps: 1200
learning_rate: 0.0002
warmup_steps: 50
val_every: 300
seed: 3
precision: auto
out_dir: runs/train_tactile_on_part
