# Stage 2 of the fast tactile segmenter (issues 22 and 25): fine-tuned from stage 1
# (diagrams/train_tactile_fast.yaml) on its three data sets and one of cracks 0.1-10 mm wide
# (the structure generator's widths since issue 25), with a real sensor's variations.
# .venv/bin/drake-crack make-dataset tactile --sensor-variation --out data/tactile_wide_varied
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_fast_wide.yaml
kind: tactile
init_weights: runs/train_tactile_fast/best.safetensors
model:
  encoder: mobilenet_v2
  output_stride: 16
  decoder_channels: 64
  crack_class_weight: 1.0          # paper: plain cross-entropy (cracks are not rare here)
  input_scale: 0.5                 # 640x480 -> 320x240
  input: difference
sources:
  - name: tactile_wide_varied
    data_dir: data/tactile_wide_varied/train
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
crop:
  size_px: 224
  crack_centred_probability: 0.5
batch_size: 8
steps: 1200
learning_rate: 0.001
warmup_steps: 50
val_every: 300
seed: 1
precision: auto
out_dir: runs/train_tactile_fast_wide
