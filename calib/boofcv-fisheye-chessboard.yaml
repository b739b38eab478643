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
   data: [ 189.9006623741752, 0., 318.73092298141466, 0.,
       189.75900460484118, 319.53593728114549, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -0.017743609581283123, 0.019346791896296518,
       -0.0089195578946742095, 0.00048797333489462462 ]
avg_reprojection_error: 0.21036369501654043
