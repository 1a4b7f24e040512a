# A tactile segmenter fast enough for one core (issue 22: ≤ 60 ms a frame at 320×240): a
# MobileNetV2 encoder and a 64-channel decoder, reading the frame against the sensor's
# no-contact reference, trained from scratch on all three tactile data sets.
# .venv/bin/drake-crack make-dataset tactile --out data/tactile
# .venv/bin/drake-crack make-dataset tactile --sensor-variation --out data/tactile_varied
# .venv/bin/drake-crack make-photo-structures --images ../shared/data/crackforest/images \
#     --masks ../shared/data/crackforest/masks --out data/photo_specs --n 24 --seed 0
# .venv/bin/drake-crack make-dataset tactile --n 0 --structures data/photo_specs \
#     --sensor-variation --out data/tactile_photo_varied
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_fast.yaml
kind: tactile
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
crop:
  size_px: 224
  crack_centred_probability: 0.5
batch_size: 8
steps: 3000
learning_rate: 0.002
warmup_steps: 100
val_every: 250
seed: 0
precision: auto
out_dir: runs/train_tactile_fast
