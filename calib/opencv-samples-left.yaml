%YAML:1.0
---
image_width: 640
image_height: 480
camera_name: opencv-samples-left
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 536.07350157501185, 0., 342.37155204205902, 0.,
       536.01584265170914, 235.5336473993807, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.2651241452366716, -0.046301983472975851,
       0.0018331474241384238, -0.00031560014408501798,
       0.25124763501547592 ]
avg_reprojection_error: 0.40875947820686515
