# A ROS sensor_msgs/CameraInfo calibration, as ROS camera_calibration writes it (ost.yaml) and
# camera_info_manager reads it: a RealSense-D435-like colour camera at 640x480, whose driver
# publishes zero distortion. configs/camera_ros.toml uses it; calibrate your own unit.
image_width: 640
image_height: 480
camera_name: d435_color
camera_matrix:
  rows: 3
  cols: 3
  data: [607.300000, 0.000000, 320.600000,
         0.000000, 607.600000, 241.200000,
         0.000000, 0.000000, 1.000000]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.000000, 0.000000, 0.000000, 0.000000, 0.000000]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.000000, 0.000000, 0.000000, 0.000000, 1.000000, 0.000000, 0.000000, 0.000000, 1.000000]
projection_matrix:
  rows: 3
  cols: 4
  data: [607.300000, 0.000000, 320.600000, 0.000000, 0.000000, 607.600000, 241.200000, 0.000000, 0.000000, 0.000000, 1.000000, 0.000000]
