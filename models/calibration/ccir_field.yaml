image_width: 768
image_height: 288
K:
- - 927.0828432678942
  - 0.0
  - 383.757025316691
- - 0.0
  - 463.5379610248053
  - 143.25582035095036
- - 0.0
  - 0.0
  - 1.0
dist:
- -0.12001917477793046
- 0.04916740870000221
- 0.0006352368839606001
- -0.00044379077959680823
- 0.0
distortion_model: opencv (k1, k2, p1, p2, k3)
rms_px: 0.09511568679282748
views_used: 31
views_total: 40
source: tiltrack calibrate (rendered chessboard, true lens + noise)
views_seed: 3
noise_sigma: 2.0
check_rms_vs_true_px: 0.3712552646394861
check_max_vs_true_px: 0.4528291305707179
