# tests/firmware -- the light controller: protocol codec unit tests (host build of the firmware's
# C sources) and firmware-in-the-loop tests (the real ELF in simavr, label firmware-sim).

m23_add_test(NAME firmware/protocol_codec SRCS protocol_codec_test.cc LINK_LIBS m23::protocol)

if(TARGET m23::firmware_sim AND M23_FIRMWARE_ELF)
  # Raw termios client + event log shared by the firmware-in-the-loop tests.
  m23_add_library(NAME firmware_sim_client
    SRCS sim_client.cc
    PUBLIC_LINK_LIBS m23::firmware_sim m23::protocol)
  target_compile_definitions(m23_firmware_sim_client PRIVATE M23_FIRMWARE_ELF="${M23_FIRMWARE_ELF}")

  # Two executables so that ctest -j can overlap them; each takes ~10-20 s of real time.
  m23_add_test(NAME firmware/sim_protocol SRCS sim_protocol_test.cc
               LINK_LIBS m23::firmware_sim_client LABELS firmware-sim TIMEOUT 120)
  m23_add_test(NAME firmware/sim_safety SRCS sim_safety_test.cc
               LINK_LIBS m23::firmware_sim_client LABELS firmware-sim TIMEOUT 120)
  m23_add_test(NAME firmware/sim_stage SRCS sim_stage_test.cc
               LINK_LIBS m23::firmware_sim_client LABELS firmware-sim TIMEOUT 180)
  add_dependencies(firmware_sim_stage m23_firmware_elf)
  add_dependencies(firmware_sim_protocol m23_firmware_elf)
  add_dependencies(firmware_sim_safety m23_firmware_elf)
else()
  message(WARNING "firmware-in-the-loop tests (label firmware-sim) skipped: they need avr-gcc "
                  "(M23_FIRMWARE_ELF) and simavr (m23::firmware_sim)")
endif()
