%YAML:1.0
---
image_width: 640
image_height: 480
camera_name: opencv-samples-right
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 542.34855307016153, 0., 328.32289407532238, 0.,
       541.609922817133, 246.94835454036732, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.28055359851175404, 0.10433270275657749,
       -0.0005588954181264522, 0.0013011849905700842,
       -0.023719224808022316 ]
avg_reprojection_error: 0.45845705857890245
