# models/weights/vision_wide.safetensors, fine-tuned for every width an inspector meets (issue 25;
# the default, diagrams/train_vision_every_width.yaml, does it better): the mixed model
# (diagrams/train_vision_mixed.yaml, vision_mixed.safetensors) trained on renders whose cracks
# are drawn log-uniform from 0.1 to 10 mm wide (the generator's default), with the real road-crack
# photos of ../shared/data/crackforest/ (CrackForest, non-commercial research use only; read from
# there, never copied into this repository) kept beside them so the real-photo skill is not lost.
# On two CPU cores:
# .venv/bin/drake-crack make-dataset vision --n 400 --out data/vision_wide --workers 2
# .venv/bin/drake-crack train vision --config diagrams/train_vision_wide.yaml
kind: vision
model:
  encoder: resnet18
  output_stride: 16
  decoder_channels: 128
  crack_class_weight: 10.0         # paper: crack pixels weighted 10x
init_weights: models/weights/vision_mixed.safetensors
sources:
  - name: synthetic_wide
    data_dir: data/vision_wide
    weight: 0.6
    val_fraction: 0.1
  - name: crackforest
    images_dir: ../shared/data/crackforest/images
    masks_dir: ../shared/data/crackforest/masks
    weight: 0.4
    val_fraction: 0.2
    real: true
tolerance_px: 2.0                  # the crack benchmarks' tolerance
crop:
  size_px: 320
  scale: 0.3                       # a camera nearer or farther than in the photos
  rotation_deg: 45.0
  white_balance: 0.12
  saturation: 0.4
  defocus_probability: 0.2
  defocus_radius_px: 2.0
  motion_blur_probability: 0.2
  motion_blur_px: 7.0
  jpeg_probability: 0.5
  jpeg_quality: [35, 95]
batch_size: 8
steps: 500
learning_rate: 0.0002
warmup_steps: 30
val_every: 100
seed: 0
precision: auto
out_dir: runs/train_vision_wide
