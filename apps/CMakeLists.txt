# apps: the merge23d executable; it links module libraries, never their sources.
m23_add_executable(NAME merge23d
  SRCS
    main.cc
    command.cc
    bench_command.cc
    eval_command.cc
    merge_command.cc
    ps_command.cc
    capture_command.cc
    calibrate_command.cc
    process_command.cc
    rig_command.cc
    serve_command.cc
    simulate_command.cc
  LINK_LIBS
    m23::core
    m23::reconstruct
    m23::photometric
    m23::baselines
    m23::bench
    m23::light
    m23::camera
    m23::capture
    m23::pipeline
    m23::service
    CLI11::CLI11
)
target_compile_definitions(merge23d PRIVATE M23_VERSION="${PROJECT_VERSION}")
if(TARGET m23::firmware_sim AND M23_FIRMWARE_ELF)
  target_link_libraries(merge23d PRIVATE m23::firmware_sim m23::soak_bench)
  target_compile_definitions(merge23d PRIVATE M23_HAVE_LIGHT_SIM M23_FIRMWARE_ELF="${M23_FIRMWARE_ELF}")
  add_dependencies(merge23d m23_firmware_elf)
endif()
