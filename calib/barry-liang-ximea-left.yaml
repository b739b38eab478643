%YAML:1.0
---
image_width: 640
image_height: 512
camera_name: barry-liang-ximea-left
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 518.92341896281073, 0., 315.39089339989977, 0.,
       519.20455122576504, 249.66968085203095, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.05650161362003036, 0.090992113447072712,
       -5.339057390068361e-05, 0.0022394352827706135,
       -0.016195168511552165 ]
avg_reprojection_error: 0.15447953434426076
