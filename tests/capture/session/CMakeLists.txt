# Tests of capture/session: the store, the sequencer against the fakes, and kill -9 + resume.
m23_add_test(NAME capture/session_store SRCS session_store_test.cc
  LINK_LIBS m23::session LABELS session TIMEOUT 30)
