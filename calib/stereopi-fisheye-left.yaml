%YAML:1.0
---
image_width: 640
image_height: 480
camera_name: stereopi-fisheye-left
fisheye_model: 1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 328.06312590854367, 0., 343.33220670584814, 0.,
       328.96939809484337, 237.96273408474082, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -0.004154077905253681, -0.052177730989963297,
       -0.0083311481907775292, 0.018393385696887778 ]
avg_reprojection_error: 2.7157559459792759
