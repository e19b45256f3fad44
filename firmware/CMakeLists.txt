# firmware/ -- the light controller: AVR firmware (avr-gcc, outside the host toolchain), the host
# build of its protocol (m23::protocol) and the simavr harness (m23::firmware_sim, m23-lightsim).

# ---- protocol, host build -----------------------------------------------------------------------
set(M23_PROTOCOL_SRCS
  protocol/cobs_crc.c
  protocol/framing.c
  protocol/messages.c
)
m23_add_library(NAME protocol SRCS ${M23_PROTOCOL_SRCS} protocol/names.c)
set_target_properties(m23_protocol PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF)
target_compile_options(m23_protocol PRIVATE
  $<$<COMPILE_LANGUAGE:C>:-Wall -Wextra -Wpedantic -Wconversion $<$<BOOL:${M23_WERROR}>:-Werror>>)

# ---- firmware ELF (avr-gcc) -------------------------------------------------------------------------
set(M23_FIRMWARE_MCU atmega328p CACHE STRING "AVR part the light controller firmware is built for")
set(M23_FIRMWARE_F_CPU 16000000 CACHE STRING "Clock of the light controller, Hz")
set(M23_FIRMWARE_FLASH_LIMIT 28672 CACHE STRING "Flash budget of the firmware, bytes (28 KB)")
find_program(M23_AVR_GCC avr-gcc)
find_program(M23_AVR_SIZE avr-size)
find_program(M23_AVR_OBJCOPY avr-objcopy)

set(fw_srcs
  main.c commands.c control.c leds.c report.c safety.c serial.c settings.c stage.c trigger.c
  ${M23_PROTOCOL_SRCS})
set(fw_headers
  pins.h version.h commands.h control.h leds.h report.h safety.h serial.h settings.h stage.h trigger.h
  protocol/protocol.h)
list(TRANSFORM fw_srcs PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
list(TRANSFORM fw_headers PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/)
get_filename_component(m23_source_root ${CMAKE_CURRENT_SOURCE_DIR} DIRECTORY)

if(M23_AVR_GCC AND M23_AVR_SIZE)
  set(fw_dir ${CMAKE_BINARY_DIR}/firmware)
  set(fw_elf ${fw_dir}/m23_light_controller.elf)
  set(fw_tmp ${fw_dir}/m23_light_controller.elf.unchecked)
  set(fw_flags
    -mmcu=${M23_FIRMWARE_MCU} -DF_CPU=${M23_FIRMWARE_F_CPU}UL -std=gnu99 -Os -gdwarf-2
    -Wall -Wextra -Wstrict-prototypes -ffunction-sections -fdata-sections -fshort-enums
    -I${m23_source_root})
  if(M23_WERROR)
    list(APPEND fw_flags -Werror)
  endif()
  set(fw_outputs ${fw_elf})
  set(fw_hex_cmd)
  if(M23_AVR_OBJCOPY)
    list(APPEND fw_outputs ${fw_dir}/m23_light_controller.hex)
    set(fw_hex_cmd COMMAND ${M23_AVR_OBJCOPY} -O ihex -R .eeprom -R .fuse ${fw_elf}
                           ${fw_dir}/m23_light_controller.hex)
  endif()
  # Built as one compiler call (small program, whole-program view). The size check runs on a
  # temporary name so that an over-budget ELF never looks up to date.
  add_custom_command(
    OUTPUT ${fw_outputs}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${fw_dir}
    COMMAND ${M23_AVR_GCC} ${fw_flags} ${fw_srcs} -Wl,--gc-sections
            -Wl,-Map=${fw_dir}/m23_light_controller.map -o ${fw_tmp}
    COMMAND ${CMAKE_COMMAND} -DAVR_SIZE=${M23_AVR_SIZE} -DELF=${fw_tmp} -DMCU=${M23_FIRMWARE_MCU}
            -DFLASH_LIMIT=${M23_FIRMWARE_FLASH_LIMIT} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_size.cmake
    COMMAND ${CMAKE_COMMAND} -E rename ${fw_tmp} ${fw_elf}
    ${fw_hex_cmd}
    DEPENDS ${fw_srcs} ${fw_headers} ${CMAKE_CURRENT_SOURCE_DIR}/check_size.cmake
    COMMENT "Building AVR firmware ${fw_elf} (avr-gcc, ${M23_FIRMWARE_MCU})"
    VERBATIM)
  add_custom_target(m23_firmware_elf ALL DEPENDS ${fw_outputs})
  set(M23_FIRMWARE_ELF ${fw_elf} CACHE FILEPATH "Light controller firmware ELF (built)" FORCE)
else()
  message(WARNING "avr-gcc/avr-size not found: the light controller firmware and its "
                  "firmware-in-the-loop tests are skipped (Debian: gcc-avr avr-libc binutils-avr)")
  unset(M23_FIRMWARE_ELF CACHE)
endif()

# ---- simulator harness (simavr) ---------------------------------------------------------------------
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(M23_SIMAVR IMPORTED_TARGET simavr simavrparts libelf)
endif()
if(M23_SIMAVR_FOUND)
  find_package(Threads REQUIRED)
  m23_add_library(NAME firmware_sim
    SRCS sim/light_sim.cc
    PRIVATE_LINK_LIBS PkgConfig::M23_SIMAVR util Threads::Threads)

  add_executable(m23-lightsim sim/lightsim_main.cc)
  target_compile_options(m23-lightsim PRIVATE ${M23_WARNINGS})
  target_compile_definitions(m23-lightsim PRIVATE M23_FIRMWARE_ELF_DEFAULT="${M23_FIRMWARE_ELF}")
  target_link_libraries(m23-lightsim PRIVATE m23::firmware_sim)
  if(TARGET m23_firmware_elf)
    add_dependencies(m23-lightsim m23_firmware_elf)
  endif()
else()
  message(WARNING "simavr not found through pkg-config (simavr, simavrparts, libelf): the "
                  "simulator harness and the firmware-in-the-loop tests are skipped "
                  "(Debian: libsimavr-dev libsimavrparts1 libelf-dev)")
endif()
