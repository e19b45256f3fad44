# Prints avr-size output for the firmware ELF and fails if flash use exceeds the limit.
#   cmake -DAVR_SIZE=... -DELF=... -DMCU=... -DFLASH_LIMIT=bytes -P check_size.cmake
execute_process(COMMAND ${AVR_SIZE} -C --mcu=${MCU} ${ELF}
                OUTPUT_VARIABLE report RESULT_VARIABLE rc1)
if(NOT rc1 EQUAL 0)
  message(FATAL_ERROR "avr-size failed on ${ELF}")
endif()
message("${report}")
# "Program: N bytes" is flash (.text + .data + .bootloader); "Data: N bytes" static RAM.
string(REGEX MATCH "Program:[ \t]*([0-9]+)" _ "${report}")
set(flash ${CMAKE_MATCH_1})
string(REGEX MATCH "Data:[ \t]*([0-9]+)" _ "${report}")
set(ram ${CMAKE_MATCH_1})
if(NOT flash OR NOT ram)
  message(FATAL_ERROR "could not read flash/RAM use from avr-size output:\n${report}")
endif()
message("firmware: flash ${flash} bytes (limit ${FLASH_LIMIT}), static RAM ${ram} bytes")
if(flash GREATER FLASH_LIMIT)
  message(FATAL_ERROR "firmware: flash use ${flash} bytes exceeds the ${FLASH_LIMIT}-byte budget")
endif()
