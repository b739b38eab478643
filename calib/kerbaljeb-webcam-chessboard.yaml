%YAML:1.0
---
image_width: 1920
image_height: 1080
camera_name: kerbaljeb-webcam-chessboard
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1358.6427100465166, 0., 974.28921622304097, 0.,
       1345.1700540709992, 587.10057042914809, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.34193770982450006, 0.12009370042230957,
       -0.0010267928676586443, -0.00039896265510954972,
       -0.02408913974390264 ]
avg_reprojection_error: 1.1804706201594874
