# The tactile segmenter fine-tuned on the data set with a real sensor's variations (issue 22),
# from the shipped model, with the plain data set beside it so it does not forget it.
# .venv/bin/drake-crack make-dataset tactile --out data/tactile
# .venv/bin/drake-crack make-dataset tactile --sensor-variation --out data/tactile_varied
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_varied.yaml
kind: tactile
init_weights: models/weights/tactile_rgb.safetensors
model:
  encoder: resnet18
  output_stride: 16
  decoder_channels: 128
  crack_class_weight: 1.0          # paper: plain cross-entropy (cracks are not rare here)
  input_scale: 0.5                 # 640x480 -> 320x240
sources:
  - name: tactile_varied
    data_dir: data/tactile_varied/train
    weight: 2.0
    val_fraction: 0.15
    max_val_images: 60
  - name: tactile
    data_dir: data/tactile/train
    weight: 1.0
    val_fraction: 0.15
    max_val_images: 40
crop:
  size_px: 224
  crack_centred_probability: 0.5
batch_size: 8
steps: 600
learning_rate: 0.0003
warmup_steps: 50
val_every: 100
seed: 0
precision: auto
out_dir: runs/train_tactile_varied
