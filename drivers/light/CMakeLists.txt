# drivers/light: the LightController interface, our firmware's serial driver, the fake.
find_package(PkgConfig REQUIRED)
pkg_check_modules(M23_SERIALPORT REQUIRED IMPORTED_TARGET libserialport)
m23_add_library(NAME light
  SRCS
    fake_light_controller.cc
    light_controller.cc
    port_list.cc
    internal/serial_light_controller.cc
    internal/serial_port.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    m23::protocol
    PkgConfig::M23_SERIALPORT
    Threads::Threads
)
