# diagrams/sim_default.yaml's inspection with the camera's depth as a perfect render plus noise
# (camera.depth_model: !Gaussian), the model before active stereo: it sees the floor of every
# gap, which a D435 does not. For comparison with the default !Stereo (BENCHMARKS.md).
#   .venv/bin/drake-crack bench --scenario diagrams/sim_gaussian_depth.yaml --out runs/bench_gauss
camera:
  depth_model: !Gaussian
    depth_sigma_per_m2: 0.004      # D435i: ~1 mm RMS at 0.5 m, growing with z^2
    depth_unit_m: 0.001            # D435i default depth unit
    edge_dropout: 0.6
    random_dropout: 0.002
