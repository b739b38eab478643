%YAML:1.0
---
image_width: 1280
image_height: 960
camera_name: udacity-gopro-wide
fisheye_model: 1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 563.68003352380663, 0., 651.30875330064589, 0.,
       564.77873723598486, 499.16417549258938, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ 0.070472743170308619, -0.016650921530513622,
       0.017387526301015449, -0.0062705393372921216 ]
avg_reprojection_error: 0.44434621246471795
