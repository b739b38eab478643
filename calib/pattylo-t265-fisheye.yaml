%YAML:1.0
---
image_width: 848
image_height: 800
camera_name: pattylo-t265-fisheye
fisheye_model: 1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 288.30477535639227, 0., 424.52180565276893, 0.,
       286.03082857085906, 397.00204853924726, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -0.019420062076883137, 0.080326576050048684,
       -0.11995668499453255, 0.056440536490287449 ]
avg_reprojection_error: 0.17485971910419226
