%YAML:1.0
---
camera_name: "A"
image_width: 1920
image_height: 1080
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1501.25, 0.25, 959.5, 0,
       1499.75, 539.5, 0, 0,
       1 ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.12, 0.01, 1e-04, -2e-04,
       0.001 ]
fisheye_model: 0
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ -0.9726065867986433, -0.09018472907232522, -0.21425018543292926, -0.0444166615562881,
       0.9767928636847218, -0.2095300971955928, 0.22817446722209614, -0.19427407469024713,
       -0.9540408777464207 ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 120, -1500, 3250 ]
length_unit: "mm"
