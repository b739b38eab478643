%YAML:1.0
---
image_width: 1920
image_height: 1080
camera_name: kerbaljeb-webcam-chessboard
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1358.6143992848467, 0., 974.27606549159702, 0.,
       1345.1455418715975, 587.11572737046447, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.34192554608622433, 0.12009121919779811,
       -0.0010297835428467758, -0.00039683314924868635,
       -0.024094430223841692 ]
avg_reprojection_error: 1.1804799043356335
