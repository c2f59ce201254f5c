image_width: 768
image_height: 288
K:
- - 927.072267327306
  - 0.0
  - 383.4632811902285
- - 0.0
  - 463.5375822558125
  - 143.49413003189363
- - 0.0
  - 0.0
  - 1.0
dist:
- -0.11992463379207627
- 0.04988250096682745
- 0.0008067762651715229
- -0.0005088588880163788
- 0.0
distortion_model: opencv (k1, k2, p1, p2, k3)
rms_px: 0.06665695920420037
views_used: 187
views_total: 200
source: tiltrack calibrate (rendered charuco, true lens + noise)
target: CharucoSpec(squares=(19, 13), square_m=0.02, marker_m=0.012, dictionary='DICT_4X4_250')
views_seed: 3
noise_sigma: 2.0
check_rms_vs_true_px: 0.03935910379784557
check_max_vs_true_px: 0.05411608417247647
