%YAML:1.0
---
image_width: 1280
image_height: 720
camera_name: udacity-carnd-camera-cal
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1158.7760529235179, 0., 669.64324216535226, 0.,
       1154.0790871229983, 388.07501320841931, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.25678872123666069, 0.043455641403724356,
       -0.00068729241878269477, 0.00012555305396000108,
       -0.11516062202765305 ]
avg_reprojection_error: 0.85290411812553391
