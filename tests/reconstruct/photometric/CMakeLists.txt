m23_add_test(NAME reconstruct/photometric_synthetic SRCS synthetic_ps_test.cc LINK_LIBS m23::photometric m23::pipeline m23::image opencv_imgproc)
m23_add_test(NAME reconstruct/photometric_uw SRCS uw_test.cc LINK_LIBS m23::photometric m23::pipeline m23::image opencv_imgproc)
