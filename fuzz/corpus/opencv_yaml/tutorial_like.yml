%YAML:1.0
---
calibration_time: "Mon 01 Jan 2024 00:00:00"
image_width: 640
image_height: 480
flags: 0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 4.5e+02, 0., 3.2e+02, 0.,
       4.5e+02, 2.4e+02, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ 0.1, -1.0,
       1.0e-04, -4.0e-04,
       2.9 ]
avg_reprojection_error: 0.18
# comment
board:
   size: [ 5, 7 ]
   names:
      - "a # b"
      - b
   point: { x: 1, y: 2 }
views:
   - { id: 1 }
   -
      id: 2
   - id: 3
     ok: 1
rvec: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 0., 0., 1.5707963267948966 ]
tvec: !!opencv-matrix
   rows: 1
   cols: 3
   dt: d
   data: [ 100., 200., 3000. ]
length_unit: 'mm'
