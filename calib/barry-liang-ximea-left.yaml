%YAML:1.0
---
image_width: 640
image_height: 512
camera_name: barry-liang-ximea-left
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 519.38289334368267, 0., 315.68119635810876, 0.,
       519.6244714592533, 249.73464943041995, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.058564442051537172, 0.10813415005649146,
       -9.351145870275649e-05, 0.0023517544340336261,
       -0.04646080016410873 ]
avg_reprojection_error: 0.14878782070913435
