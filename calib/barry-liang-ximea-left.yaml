%YAML:1.0
---
image_width: 640
image_height: 512
camera_name: barry-liang-ximea-left
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 519.38315279278152, 0., 315.68147021152487, 0.,
       519.62476463288726, 249.73475774330578, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.058564382330666513, 0.10813443022460902,
       -9.3514636314764605e-05, 0.0023518915448183146,
       -0.046461441726176972 ]
avg_reprojection_error: 0.14878916029776207
