%YAML:1.0
---
image_width: 640
image_height: 480
camera_name: opencv-samples-left
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 536.07349888862927, 0., 342.37153990965436, 0.,
       536.01583948196662, 235.53363128315945, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.26512386005121885, -0.04630392632522088,
       0.0018331527555493835, -0.00031560562799213751,
       0.25125086951971204 ]
avg_reprojection_error: 0.4087597967389176
