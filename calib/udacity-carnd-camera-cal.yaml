%YAML:1.0
---
image_width: 1280
image_height: 720
camera_name: udacity-carnd-camera-cal
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1158.784519612025, 0., 669.57918550401985, 0.,
       1154.0990977617485, 388.15434993159067, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.2556796642477413, 0.035285764853334609,
       -0.00069109665643529413, 0.00011714616218011558,
       -0.098942283156813721 ]
avg_reprojection_error: 0.85121464351997644
