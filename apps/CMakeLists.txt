# apps: the merge23d executable; it links module libraries, never their sources.
m23_add_executable(NAME merge23d
  SRCS
    main.cc
    command.cc
    bench_command.cc
    eval_command.cc
    simulate_command.cc
  LINK_LIBS
    m23::core
    m23::reconstruct
    m23::bench
    CLI11::CLI11
)
target_compile_definitions(merge23d PRIVATE M23_VERSION="${PROJECT_VERSION}")
