# The first tactile segmenter, shipped as models/weights/tactile_rgb.safetensors (the default
# until issue 22 replaced it; about 15 min on two cores).
# .venv/bin/drake-crack make-dataset tactile --out data/tactile
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_cpu.yaml
kind: tactile
model:
  encoder: resnet18
  output_stride: 16
  decoder_channels: 128
  crack_class_weight: 1.0          # paper: plain cross-entropy (cracks are not rare here)
  input_scale: 0.5                 # 640x480 -> 320x240
sources:
  - name: tactile
    data_dir: data/tactile/train
    val_fraction: 0.15
    max_val_images: 60
crop:
  size_px: 224
  crack_centred_probability: 0.5
batch_size: 8
steps: 700
learning_rate: 0.001
val_every: 100
seed: 0
precision: auto
out_dir: runs/train_tactile_cpu
