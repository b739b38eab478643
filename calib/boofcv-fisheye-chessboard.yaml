%YAML:1.0
---
image_width: 640
image_height: 720
camera_name: boofcv-fisheye-chessboard
fisheye_model: 1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 193.00774686190132, 0., 319.51762326772484, 0.,
       193.84730198587866, 321.2578800084413, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ 0.017924175739220019, -0.039638636421131267,
       0.022449237893974256, -0.0048756340490090809 ]
avg_reprojection_error: 1.020476411093836
