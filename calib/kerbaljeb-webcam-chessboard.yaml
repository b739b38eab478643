%YAML:1.0
---
image_width: 1920
image_height: 1080
camera_name: kerbaljeb-webcam-chessboard
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1358.6143994205233, 0., 974.2760655625151, 0.,
       1345.1455419890658, 587.11572739636517, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.34192554636316319, 0.12009121979894531,
       -0.0010297835345071307, -0.00039683315876549362,
       -0.024094430656773923 ]
avg_reprojection_error: 1.1804799043356307
