//! Triangulation stage: ArUco racket and shuttle detection in both images, stereo triangulation (built by the stages issue).
