image_width: 768
image_height: 288
K:
- - 927.0673519243421
  - 0.0
  - 383.4742084687739
- - 0.0
  - 463.5338150328009
  - 143.49329538389105
- - 0.0
  - 0.0
  - 1.0
dist:
- -0.11990751996633346
- 0.04984365182603851
- 0.0008092392281210089
- -0.0005069880204888525
- 0.0
distortion_model: opencv (k1, k2, p1, p2, k3)
rms_px: 0.0665054927987767
views_used: 185
views_total: 200
source: tiltrack calibrate (rendered charuco, true lens + noise)
target: CharucoSpec(squares=(19, 13), square_m=0.02, marker_m=0.012, dictionary='DICT_4X4_250')
views_seed: 3
noise_sigma: 2.0
check_rms_vs_true_px: 0.028328491594551145
check_max_vs_true_px: 0.04134221841246537
