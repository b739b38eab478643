%YAML:1.0
---
image_width: 640
image_height: 480
camera_name: opencv-samples-left
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 532.87731190265572, 0., 342.25427229151109, 0.,
       532.96918875776032, 234.05920933449573, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.28552414797758424, 0.064270624745107363,
       0.0010454699481159391, -4.8708857664779354e-05,
       0.077539010495942987 ]
avg_reprojection_error: 0.17854203903586882
