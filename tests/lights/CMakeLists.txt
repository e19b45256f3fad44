m23_add_test(NAME lights/files SRCS lights_test.cc LINK_LIBS m23::lights)
