%YAML:1.0
---
image_width: 848
image_height: 800
camera_name: pattylo-t265-fisheye
fisheye_model: 1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 291.06141796614929, 0., 424.06769593456755, 0.,
       288.7366136102342, 396.42220499512541, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ 0.013126736401598678, -0.13624908231765701,
       0.34372246074567359, -0.23372827565361956 ]
avg_reprojection_error: 0.56346822000437291
