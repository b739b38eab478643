%YAML:1.0
---
image_width: 640
image_height: 480
camera_name: opencv-samples-right
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 537.37009578090021, 0., 327.28449153185625, 0.,
       536.92082290470512, 249.057331859968, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.29717936613423562, 0.15052197304401349,
       -0.00073486381070484981, 0.00035874844608884462,
       -0.069085751476304066 ]
avg_reprojection_error: 0.18404614573556824
