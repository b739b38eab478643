%YAML:1.0
---
image_width: 1280
image_height: 720
camera_name: udacity-carnd-camera-cal
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1158.7687983914259, 0., 669.65947005634746, 0.,
       1154.0632655412496, 388.06742852828756, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.2567136487146271, 0.042922517249502148,
       -0.00068709419629737882, 0.00012385806097932987,
       -0.11397946169880116 ]
avg_reprojection_error: 0.85290606949200976
