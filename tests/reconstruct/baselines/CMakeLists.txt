m23_add_test(NAME baselines/poisson SRCS poisson_test.cc LINK_LIBS m23::baselines)
m23_add_test(NAME baselines/nehab SRCS nehab_test.cc LINK_LIBS m23::baselines)
