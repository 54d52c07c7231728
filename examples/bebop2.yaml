# Parrot Bebop 2 front camera, 856x480, as deixis's simulator uses it
# (ROS camera_info calibration-file layout; no distortion: the rendered
# frames are pinhole).
image_width: 856
image_height: 480
camera_name: bebop2
camera_matrix:
  rows: 3
  cols: 3
  data: [537.292878, 0, 427.331854, 0, 527.000348, 240.226888, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
