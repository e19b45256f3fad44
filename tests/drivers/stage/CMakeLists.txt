m23_add_test(NAME drivers/stage SRCS turntable_test.cc LINK_LIBS m23::stage m23::light)

# The turntable driver over the real serial driver and the real firmware in simavr.
if(TARGET m23::firmware_sim AND M23_FIRMWARE_ELF)
  m23_add_test(NAME drivers/stage_sim SRCS turntable_sim_test.cc
               LINK_LIBS m23::stage m23::light m23::firmware_sim LABELS firmware-sim TIMEOUT 180)
  target_compile_definitions(drivers_stage_sim PRIVATE M23_FIRMWARE_ELF="${M23_FIRMWARE_ELF}")
  add_dependencies(drivers_stage_sim m23_firmware_elf)
endif()
