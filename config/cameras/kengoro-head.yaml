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
   data: [ -6.1394061351492046e-01, -3.3444988671471682e-01,
       7.1499664079870762e-01, -7.8935221737632633e-01,
       2.6012768966700195e-01, -5.5610849839899479e-01, 0.,
       -9.0580177651902460e-01, -4.2370171306590088e-01 ]
T_base_left: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 9.9953069939234918e-02, 2.5653947064730606e-02,
       1.5400000000000000e+00 ]
