# The tactile segmenter that reads each frame against the sensor's no-contact reference frame
# (issue 22; `model.input: difference`), fine-tuned from the shipped rgb model on the plain data
# set and the one with a real sensor's variations, both with their references.
# .venv/bin/drake-crack make-dataset tactile --out data/tactile
# .venv/bin/drake-crack make-dataset tactile --sensor-variation --out data/tactile_varied
# .venv/bin/drake-crack train tactile --config diagrams/train_tactile_difference.yaml
kind: tactile
init_weights: models/weights/tactile_rgb.safetensors
model:
  encoder: resnet18
  output_stride: 16
  decoder_channels: 128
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
crop:
  size_px: 224
  crack_centred_probability: 0.5
batch_size: 8
steps: 1600
learning_rate: 0.001
warmup_steps: 50
val_every: 200
seed: 0
precision: auto
out_dir: runs/train_tactile_difference
