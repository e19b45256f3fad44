m23_add_test(NAME capture/calibration_sphere_fit SRCS sphere_fit_test.cc LINK_LIBS m23::calibration)
m23_add_test(NAME capture/calibration_camera SRCS camera_calibration_test.cc LINK_LIBS m23::calibration opencv_imgproc opencv_calib3d)
m23_add_test(NAME capture/calibration_lights_io SRCS lights_io_test.cc LINK_LIBS m23::calibration m23::photometric)
m23_add_test(NAME capture/calibration_uw_chrome SRCS uw_chrome_test.cc LINK_LIBS m23::calibration m23::camera m23::photometric opencv_imgproc)
