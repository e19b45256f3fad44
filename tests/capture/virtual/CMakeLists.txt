m23_add_test(NAME capture/virtual_scene SRCS scene_test.cc LINK_LIBS m23::virtual_rig opencv_imgcodecs TIMEOUT 120)
