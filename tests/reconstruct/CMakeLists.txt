m23_add_test(NAME reconstruct/evaluation SRCS evaluation_test.cc LINK_LIBS m23::reconstruct)
m23_add_test(NAME reconstruct/synthetic SRCS synthetic_test.cc LINK_LIBS m23::reconstruct)
