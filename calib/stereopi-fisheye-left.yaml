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
   data: [ 335.43400900779721, 0., 345.1761834207968, 0.,
       335.25575733087908, 232.84395410824774, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -0.025418728793441911, -0.013302181355449898,
       0.014849191727784808, -0.0071720841239073683 ]
avg_reprojection_error: 0.10983372132680681
