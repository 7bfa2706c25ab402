%YAML:1.0
---
camera_name: "C"
image_width: 800
image_height: 600
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 300, 0, 400, 0,
       300, 300, 0, 0,
       1 ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 4
   dt: d
   data: [ 0.05, -0.01, 0.002, -5e-04 ]
fisheye_model: 1
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1, 0, 0, 0,
       1, 0, 0, 0,
       1 ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 0, 0, 0 ]
length_unit: "m"
