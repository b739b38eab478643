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
   data: [ 288.45104120049302, 0., 424.56062863893186, 0.,
       286.16593398459236, 396.84948574899857, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -0.020868156432690091, 0.084283640969729248,
       -0.12574330602118008, 0.059434293283823936 ]
avg_reprojection_error: 0.14785647057027165
