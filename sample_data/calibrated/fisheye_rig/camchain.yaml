cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [0.0123, -0.0061, 0.00213, -0.00041]
  distortion_model: equidistant
  intrinsics: [285.72, 286.14, 399.31, 401.22]
  resolution: [800, 800]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.8191520442889917, 0.0, -0.5735764363510459, -0.20478801107224792]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.5735764363510459, 0.0, 0.8191520442889918, -0.14339410908776148]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [0.0118, -0.0057, 0.00195, -0.00038]
  distortion_model: equidistant
  intrinsics: [284.95, 285.3, 402.07, 398.64]
  resolution: [800, 800]
  rostopic: /cam1/image_raw
