# Stage 4 of the fast tactile segmenter (issue 25): the shipped tactile_default (stage 3,
# diagrams/train_tactile_fast_long.yaml) fine-tuned with two sets of cracks 0.15-1 mm wide beside
# its five. Why: trained on 0.5-3 mm, it marks a 0.3 mm crack about a gel pixel too wide each
# side (the width sweep's 0.3 mm width error, 0.059 mm against 0.05). The seed is stage 3's, so the
# five sets' validation splits are the ones stage 3 did not train on.
# .venv/bin/drake-crack make-dataset tactile --crack-widths-mm 0.15 1.0 --out data/tactile_narrow
# .venv/bin/drake-crack make-dataset tactile --crack-widths-mm 0.15 1.0 --sensor-variation \
#     --out data/tactile_narrow_varied
# git show 1ed8fd9:models/weights/tactile_default.safetensors > runs/tactile_stage3.safetensors
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_narrow.yaml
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
  - name: tactile_narrow
    data_dir: data/tactile_narrow/train
    val_fraction: 0.15
    max_val_images: 60
  - name: tactile_narrow_varied
    data_dir: data/tactile_narrow_varied/train
    val_fraction: 0.15
    max_val_images: 60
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
learning_rate: 0.0002
warmup_steps: 50
val_every: 300
seed: 3
precision: auto
out_dir: runs/train_tactile_narrow
