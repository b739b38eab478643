%YAML:1.0
---
image_width: 1280
image_height: 720
camera_name: udacity-carnd-camera-cal
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1158.776093767972, 0., 669.64303700727248, 0.,
       1154.0791584235878, 388.07504315435324, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.2567887620711844, 0.043454895873843748,
       -0.00068731424712395201, 0.00012555446378929828,
       -0.11515880393835008 ]
avg_reprojection_error: 0.8529036383947951
