# Stage 3 of the fast tactile segmenter (issue 22), the shipped tactile_default: stage 2 (the
# default before it, diagrams/train_tactile_fast_forks.yaml, shipped at 8c0320e) trained on for
# twice as many steps again, on the same five data sets, at a lower learning rate. Why: both
# earlier stages chose their last or next-to-last checkpoint (2750 of 3000, 1200 of 1200), so the
# model had not stopped improving. The data sets are made as in train_tactile_fast_forks.yaml;
# stage 2's weights are in git:
# git show 8c0320e:models/weights/tactile_default.safetensors > runs/tactile_stage2.safetensors
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_fast_long.yaml
# The seed (3; stage 2 used 2) also draws the validation split: 349 of these 395 validation
# images were stage 2's training images, so the checkpoint and threshold were chosen on images
# the starting model had learnt (its validation scores read high and do not compare with stage
# 2's); the held-out structures, which no stage saw, are the model's figures.
kind: tactile
init_weights: runs/tactile_stage2.safetensors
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
steps: 2400
learning_rate: 0.0003
warmup_steps: 50
val_every: 300
seed: 3
precision: auto
out_dir: runs/train_tactile_fast_long
