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
   data: [ 189.96847596002704, 0., 318.79476748839386, 0.,
       189.95661856813132, 319.42710617904851, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -0.020322578976426583, 0.020893566510793327,
       -0.0092715689790905682, 0.00051299995491394857 ]
avg_reprojection_error: 0.19874465627247048
