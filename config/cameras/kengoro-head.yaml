%YAML:1.0
---
# myoflow stereo calibration. x_right = R x_left + T (T in m); x_base = R_base_left x_left + T_base_left (m); base frame: x forward, y left, z up, origin on the floor under the robot. D = (k1, k2, p1, p2, k3).
image_width: 960
image_height: 540
K1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 840., 0., 480., 0., 840., 270., 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
K2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 840., 0., 480., 0., 840., 270., 0., 0., 1. ]
D2: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ 0., 0., 0., 0., 0. ]
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -6.5000000000000002e-02, 0., 0. ]
R_base_left: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ -6.4811862952835797e-01, -4.0681164311952484e-01,
       6.4377521626781764e-01, -7.6153938969582058e-01,
       3.4622267499534026e-01, -5.4789380107899377e-01, 0.,
       -8.4536036478028898e-01, -5.3419645605201904e-01 ]
T_base_left: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 1.0106385545967164e-01, 2.4750030165114168e-02,
       1.5400000000000000e+00 ]
