%YAML:1.0
---
image_width: 640
image_height: 480
camera_name: opencv-samples-right
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 542.34855629512583, 0., 328.32282395279867, 0.,
       541.60993721880186, 246.9483899844659, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.28055340730168099, 0.10433128944833873,
       -0.00055888162518073087, 0.0013011593279373293,
       -0.023717141216468857 ]
avg_reprojection_error: 0.45845698666720153
