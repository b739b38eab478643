%YAML:1.0
---
image_width: 1280
image_height: 720
camera_name: udacity-carnd-camera-cal
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1161.13593513572, 0., 674.25143230214383, 0.,
       1156.4862963106596, 388.42175286901994, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.2791498066791096, 0.15907588991690041,
       -0.00056514970039725422, 0.00037180668326493744,
       -0.2906843269505775 ]
avg_reprojection_error: 0.86989656518496805
