%YAML:1.0
camera_matrix: !!opencv-matrix
   rows: 2
   cols: 3
   dt: q
   data: [ &a 1, 2, [3, {x: 4}] ]
image_width: |
