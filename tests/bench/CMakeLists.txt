# The benchmarks' plumbing at small sizes (the real sizes run through `merge23d bench ...`).
m23_add_test(NAME bench/ps SRCS ps_bench_test.cc LINK_LIBS m23::bench)
m23_add_test(NAME bench/paper SRCS paper_bench_test.cc LINK_LIBS m23::bench m23::baselines)
