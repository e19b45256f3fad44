m23_add_test(NAME drivers/light_fake SRCS fake_light_controller_test.cc LINK_LIBS m23::light)
m23_add_test(NAME drivers/light_serial_errors SRCS serial_errors_test.cc LINK_LIBS m23::light m23::protocol util)

# The real serial driver against the real firmware running in simavr.
if(TARGET m23::firmware_sim AND M23_FIRMWARE_ELF)
  m23_add_test(NAME drivers/light_serial_sim SRCS serial_sim_test.cc
               LINK_LIBS m23::light m23::firmware_sim LABELS firmware-sim TIMEOUT 180)
  target_compile_definitions(drivers_light_serial_sim PRIVATE M23_FIRMWARE_ELF="${M23_FIRMWARE_ELF}")
  add_dependencies(drivers_light_serial_sim m23_firmware_elf)
endif()
