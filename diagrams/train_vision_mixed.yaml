# models/weights/vision_mixed.safetensors (the default until issue 25's every-width model was
# fine-tuned from it): the synthetic-only model (diagrams/train_vision_cpu.yaml, kept as
# models/weights/vision_synthetic.safetensors) fine-tuned on our renders plus the real road-crack
# photos of ../shared/data/crackforest/ (CrackForest, non-commercial research use only; the photos
# are read from there, never copied into this repository). On two CPU cores:
# .venv/bin/drake-crack make-dataset vision --n 500 --out data/vision --workers 2
# .venv/bin/drake-crack train vision --config diagrams/train_vision_mixed.yaml
kind: vision
model:
  encoder: resnet18
  output_stride: 16
  decoder_channels: 128
  crack_class_weight: 10.0         # paper: crack pixels weighted 10x
init_weights: models/weights/vision_synthetic.safetensors
sources:
  - name: synthetic
    data_dir: data/vision
    weight: 0.5
    val_fraction: 0.1
  - name: crackforest
    images_dir: ../shared/data/crackforest/images
    masks_dir: ../shared/data/crackforest/masks
    weight: 0.5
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
steps: 900
learning_rate: 0.0003
warmup_steps: 30
val_every: 100
seed: 0
precision: auto
out_dir: runs/train_vision_mixed
